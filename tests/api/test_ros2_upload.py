"""ROS 2 bags in: a rosbag2 MCAP written with the ROS 2 message definitions (JointState,
Imu, WrenchStamped, Float64MultiArray) ingests through POST /runs and `mrlab ingest` with a
rig profile mapping topic + field to signals; header stamps are the sample times (log
times, with a warning, for a topic without them); units to SI; the IMU quaternion gives
the needle angles. Bad input is a 4xx naming topic and field, never a 500."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from mrlab.errors import BadUpload
from mrlab.ingest.columns import Profile
from mrlab.ingest.ros2 import is_ros2, parse_mapping, read_bag
from mrlab.store.runfile import load_run
from tests.ros2_bags import LATENCY_NS, PROFILE, T0_NS, truth, write_bag

N = 300


def _post(client, headers, bag: bytes, profile: str | None = PROFILE):
    files = [("file", ("run.mcap", io.BytesIO(bag), "application/octet-stream"))]
    if profile is not None:
        files.append(("profile", ("ros.toml", io.BytesIO(profile.encode()), "application/toml")))
    return client.post("/api/v1/runs", headers=headers, files=files, data={"rig": "ros-rig"})


def _expected(key: str) -> np.ndarray:
    return np.array([truth(i)[key] for i in range(N)])


def test_a_ros2_bag_becomes_a_run(client, tokens, services):
    r = _post(client, tokens["rig"], write_bag(N))
    assert r.status_code == 201, r.text
    body = r.json()
    warnings = " | ".join(body["warnings"])
    assert "/chatter (std_msgs/msg/String) is not mapped" in warnings
    assert "/pressures (std_msgs/msg/Float64MultiArray) has no header: its sample times are the bag's log times" in warnings
    run = body["run"]
    meta = run["metadata"]
    assert meta["format"] == "ros2" and meta["ros2_time:/joint_states"] == "header.stamp"
    assert meta["ros2_time:/pressures"] == "log_time"
    sig = load_run(services.store.local(f"runs/{run['id']}.mcap"))
    stamps = T0_NS + np.arange(N) * 1_000_000
    slave = sig.topics["/slave/actuators"]
    assert np.array_equal(slave.t_ns, stamps)  # header stamps, not the log times 0.7 ms later
    np.testing.assert_allclose(slave.columns["q1_m"], _expected("slave_q1_m"), rtol=0, atol=1e-15)
    np.testing.assert_allclose(slave.columns["q2_m"], _expected("slave_q2_m"), rtol=0, atol=1e-15)
    assert "z_m" not in slave.columns  # never recorded: absent, not 0.0
    np.testing.assert_allclose(sig.topics["/master/human/actuators"].columns["q1_m"], _expected("master_q1_m"), atol=1e-15)
    imu = sig.topics["/needle/imu"]
    np.testing.assert_allclose(imu.columns["theta_rad"], _expected("theta"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(imu.columns["phi_rad"], _expected("phi"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sig.topics["/needle/load"].columns["force_n"], _expected("force_n"), atol=1e-12)
    lines = sig.topics["/lines/pressure"]
    assert np.array_equal(lines.t_ns, stamps + LATENCY_NS)  # no header: log times
    np.testing.assert_allclose(lines.columns["line1_pa"], _expected("line1_pa"), rtol=1e-12)  # kPa -> Pa
    assert {c["topic"] for c in run["channels"]} >= {"/slave/actuators", "/needle/imu", "/needle/load", "/lines/pressure"}


def test_unset_stamps_fall_back_to_log_time_with_a_warning(tmp_path):
    bag = tmp_path / "b.mcap"
    bag.write_bytes(write_bag(50, joint_stamps=False, extra_topic=False))
    frames, extra, warnings = read_bag(bag, Profile.parse(PROFILE.encode(), "p.toml"), file="b.mcap")
    assert extra["ros2_time:/joint_states"] == "log_time"
    assert any("/joint_states" in w and "50 of 50 header stamps unset" in w for w in warnings)
    assert frames["/slave/actuators"].t_ns[0] == T0_NS + LATENCY_NS


@pytest.mark.parametrize(("profile", "status", "names"), [
    (None, 422, ["/joint_states (sensor_msgs/msg/JointState)", "/needle_imu"]),
    (PROFILE.replace("position[slave_q2]", "position[slave_q9]"), 422, ["slave_q9", "/joint_states"]),
    (PROFILE.replace("wrench.force.z", "wrench.forse.z"), 422, ["wrench.forse", "/needle_wrench"]),
    (PROFILE.replace("data[1]", "data[7]"), 422, ["/pressures", "data[7]"]),
    (PROFILE.replace('"imu_qw"', '"imu_qw_m"'), 422, ["imu_qw_m"]),
    (PROFILE.replace(".position[master_q1]", ".position[master_q1]]"), 422, ["bad field path"]),
    (PROFILE.replace('"/needle_imu.orientation.w"', '"/joint_states.name"'), 422, ["/joint_states", "not a number"]),
])
def test_bad_mappings_are_4xx_naming_topic_and_field(client, tokens, profile, status, names):
    r = _post(client, tokens["rig"], write_bag(20), profile)
    assert r.status_code == status, r.text
    problem = r.json()
    assert r.headers["content-type"] == "application/problem+json" and problem["file"] == "run.mcap"
    for name in names:
        assert name in problem["detail"], (name, problem)


def test_corrupt_cdr_is_422_naming_topic_and_message(client, tokens):
    r = _post(client, tokens["rig"], write_bag(30, corrupt_at=7))
    assert r.status_code == 422, r.text
    p = r.json()
    assert p["column"] == "/joint_states" and p["row"] == 8 and "does not decode as CDR" in p["detail"]


def test_truncated_bag_is_4xx(client, tokens):
    bag = write_bag(200, chunk_size=4096)
    r = _post(client, tokens["rig"], bag[: len(bag) * 2 // 3])
    assert r.status_code == 422 and r.json()["type"].endswith("corrupt-mcap"), r.text
    files = [("file", ("run.mcap", io.BytesIO(bag[: len(bag) * 2 // 3]), "application/octet-stream")),
             ("profile", ("ros.toml", io.BytesIO(PROFILE.encode()), "application/toml"))]
    r = client.post("/api/v1/runs", headers=tokens["rig"], files=files, data={"rig": "ros-rig", "recover": "true"})
    assert r.status_code == 201, r.text
    run = r.json()["run"]
    assert run["recovered"] and 0 < run["message_count"] < 5 * 200


def test_mapping_parser_and_detection(tmp_path):
    prof = Profile.parse(PROFILE.encode(), "p.toml")
    paths = {fp.key: fp for fp in parse_mapping(prof, file="p.toml")}
    assert paths["/joint_states.position[slave_q1]"].steps == (("position", "slave_q1"),)
    assert paths["/pressures.data[0]"].column.factor == 1e3
    with pytest.raises(BadUpload, match="name a field"):
        parse_mapping(Profile.parse(b'[columns]\n"/joint_states" = "slave_q1_m"\n', "p.toml"), file="p.toml")
    bag = tmp_path / "b.mcap"
    bag.write_bytes(write_bag(5))
    assert is_ros2(bag)
    from mrlab.store.mcap.writer import RunMcapWriter

    with open(tmp_path / "rig.mcap", "wb") as fh:  # a rig's own MCAP (mrlab profile, protobuf)
        RunMcapWriter(fh).finish()
    assert not is_ros2(tmp_path / "rig.mcap")


def test_cli_ingests_a_bag_with_a_profile(tmp_path, monkeypatch, capsys):
    from mrlab.cli.main import main

    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MRLAB_AUTO_VALIDATE", "false")
    bag, prof = tmp_path / "run.mcap", tmp_path / "ros.toml"
    bag.write_bytes(write_bag(100))
    prof.write_text(PROFILE)
    assert main(["ingest", "--json", str(bag), "--rig", "ros-rig", "--profile", str(prof)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["created"] and any("/chatter" in w for w in out["warnings"])
    assert main(["ingest", "--json", str(bag), "--rig", "ros-rig"]) == 0  # same bytes: the same run
    capsys.readouterr()
