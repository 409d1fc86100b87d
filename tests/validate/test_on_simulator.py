"""The validator on simulator output (mrlab.sim, calibrated to the paper).

Every protocol of `mrlab.protocols`, simulated at its default settings (its parameters,
seed 0, on its own bench line `Protocol.line_length_m`), is validated against the latest
spec: no verdict of any check group that applies to its kind may fail, except the
simulator's known misses (KNOWN, with the figures they follow). A verdict may be
inconclusive only with a reason (the data cannot decide: an unassisted baseline judged
for an assist, a still needle's IMU lag). The other half: the same runs with injected
faults must fail the check that guards against them.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.protocols import PROTOCOLS, get_protocol
from mrlab.validate import detect_kind, load_spec, validate_run

sim = pytest.importorskip("mrlab.sim")

NAMES = [p.name for p in PROTOCOLS]
BASELINES = {p.name for p in PROTOCOLS if p.name.endswith("_baseline")}
# The simulated robot's known misses, protocol -> verdict -> the statuses it may have;
# none at present (C4 passed once the C3 experiment's unpublished path and operator drift
# were calibrated on its rms, docs/simulator.md C3/C4). A miss of a held-out prediction
# goes here with the figures it follows.
KNOWN: dict[str, dict[str, set[str]]] = {}


def baseline_of(name: str) -> str | None:
    """The unassisted baseline protocol an assisted protocol of the same kind is judged
    against (C1), by the `<name>_baseline` convention; None for baselines themselves."""
    if name in BASELINES:
        return None
    cand = f"{name}_baseline"
    return cand if cand in NAMES and get_protocol(cand).kind == get_protocol(name).kind else None


@pytest.fixture(scope="module")
def latest():
    return load_spec()


@pytest.fixture(scope="module")
def simulated():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = sim.simulate(name)  # default settings: the protocol's own bench line
        return cache[name]

    return get


@pytest.fixture(scope="module")
def validated(latest, simulated):
    cache = {}

    def get(name):
        if name not in cache:
            base = baseline_of(name)
            cache[name] = validate_run(simulated(name), latest, baseline=simulated(base) if base else None)
        return cache[name]

    return get


def _table(res) -> str:
    """The verdicts that did not pass: id, measured value, threshold, status, reason."""
    return "\n".join(f"  {v.status:12s} {v.check_id:50s} value={v.value:.4g} threshold={v.threshold:.4g} {v.unit}"
                     f"  {v.reason}" for v in res.verdicts if v.status != "pass")


@pytest.mark.parametrize("name", NAMES)
def test_no_applicable_check_fails_on_the_simulated_robot(latest, validated, name):
    proto = get_protocol(name)
    res = validated(name)
    assert res.kind == proto.kind and not res.kind_detected
    applicable = {g for g, grp in latest.groups.items() if grp.applies_to(proto.kind)}
    ran = {v.check_id.split(".")[0] for v in res.verdicts}
    assert ran == applicable, f"groups that ran {sorted(ran)} != groups that apply {sorted(applicable)}"
    known = KNOWN.get(name, {})
    got = {v.check_id: v.status for v in res.verdicts if v.check_id in known}
    assert got.keys() == known.keys() and all(got[k] in known[k] for k in known), _table(res)
    failed = [v for v in res.verdicts if v.status == "fail" and v.check_id not in known]
    assert not failed, f"{name}: failing checks\n{_table(res)}"
    silent = [v.check_id for v in res.verdicts if v.status == "inconclusive" and not v.reason.strip()]
    assert not silent, f"inconclusive without a reason: {silent}"
    own = [v for v in res.verdicts if proto.kind in latest.groups[v.check_id.split(".")[0]].kinds]
    assert own, "the protocol's own check group ran"
    if name in BASELINES:  # the unassisted reference: nothing of an assist to judge
        assert all(v.status == "inconclusive" and "unassisted" in v.reason for v in own), _table(res)
    else:  # the figures the protocol exists for are decided, not left open
        assert all(v.status == "pass" for v in own if v.check_id not in known), f"{name}: own group not all pass\n{_table(res)}"
    # IMU = FK(slave) + bias + noise on every run, moving or not
    kin = {v.check_id: v for v in res.verdicts if v.check_id.startswith("kinematics.")}
    assert kin["kinematics.theta_residual"].status == kin["kinematics.phi_residual"].status == "pass"


@pytest.mark.parametrize("name", NAMES)
def test_kind_recognised_on_simulator(simulated, name):
    run = simulated(name)
    meta = dict(run.metadata)
    meta.pop("kind", None)
    run2 = type(run)(topics=run.topics, t0_ns=run.t0_ns, events=run.events, metadata=meta)
    found, why = detect_kind(run2)
    assert found == get_protocol(name).kind, why


def test_default_settings_use_the_protocols_bench_line(simulated):
    for name in NAMES:
        proto = get_protocol(name)
        assert float(simulated(name).metadata["tubing_length_m"]) == pytest.approx(proto.line_length_m)
    assert get_protocol("chirp").line_length_m == pytest.approx(40 * 0.3048)  # A6: over 40 ft
    assert get_protocol("insertion_steps").line_length_m == pytest.approx(15 * 0.3048)  # N2: a 15 ft line


# ---------------------------------------------------------------- injected faults must fail
def _copy(run):
    from mrlab.signals import RunSignals, TopicFrame

    topics = {k: TopicFrame(fr.t_ns.copy(), {c: v.copy() for c, v in fr.columns.items()}) for k, fr in run.topics.items()}
    return RunSignals(topics=topics, t0_ns=run.t0_ns, events=list(run.events), metadata=dict(run.metadata))


def _status(res, check_id: str) -> str:
    hits = [v for v in res.verdicts if v.check_id == check_id]
    assert hits, f"no verdict {check_id}"
    return hits[0].status


def test_clipped_pressure_sensor_fails_saturation(latest, simulated):
    run = _copy(simulated("trapezoid"))
    p = run.topics["/lines/pressure"].columns["line1_pa"]
    top = np.percentile(p, 90)
    p[:] = np.minimum(p, top)  # the sensor's range ends at the 90th percentile
    res = validate_run(run, latest)
    assert _status(res, "integrity.saturation@/lines/pressure") == "fail"


def test_imu_offset_and_delay_fail_kinematics(latest, simulated):
    run = _copy(simulated("angle_compensation"))
    run.topics["/needle/imu"].columns["theta_rad"] += np.radians(3.0)
    assert _status(validate_run(run, latest), "kinematics.theta_residual") == "fail"
    late = _copy(simulated("angle_compensation"))
    late.topics["/needle/imu"].t_ns += int(0.05e9)  # IMU clock 50 ms late
    assert _status(validate_run(late, latest), "kinematics.imu_lag") == "fail"


def test_q_logged_as_absolute_strokes_fails_kinematics(latest, simulated):
    from mrlab.kinematics import absolute_stroke

    run = _copy(simulated("angle_compensation"))
    for c in ("q1_m", "q2_m"):
        run.topics["/slave/actuators"].columns[c] = absolute_stroke(run.topics["/slave/actuators"].columns[c])
    res = validate_run(run, latest)
    assert "fail" in (_status(res, "kinematics.theta_residual"), _status(res, "kinematics.phi_residual"))
    assert _status(res, "limits.stroke") == "fail"  # 54 mm + q: beyond half the rail


def test_weak_slave_fails_motion_transmission(latest, simulated):
    run = _copy(simulated("staircase"))
    s = run.topics["/slave/actuators"].columns["q1_m"]
    s *= 0.8  # 20 % of the motion lost
    assert _status(validate_run(run, latest), "motion_transmission.slope_compression") == "fail"


def test_assist_that_does_not_tear_fails_c1(latest, simulated):
    """A phantom the 20 Hz assist cannot damage: the reductions of C1 vanish."""
    params = sim.load_parameters(tissue_damage_per_newton=0.0)
    run = sim.simulate("penetration", params=params)
    res = validate_run(run, latest, baseline=simulated("penetration_baseline"))
    assert _status(res, "penetration.mean_force_reduction") == "fail"


def test_penetration_without_baseline_is_inconclusive(latest, simulated):
    res = validate_run(simulated("penetration"), latest)
    pen = [v for v in res.verdicts if v.check_id.startswith("penetration.")]
    assert pen and all(v.status == "inconclusive" and "baseline" in v.reason for v in pen)


@pytest.mark.parametrize("seed", range(8))
def test_still_imu_is_not_saturation(latest, seed):
    """virtual_fixture holds the slave against its obstacle: the IMU's (noise-free)
    quaternion stays exactly constant but for a few steps, which must not read as a
    clipped sensor (it did on seeds 5 and 7)."""
    res = validate_run(sim.simulate("virtual_fixture", seed=seed), latest)
    sat = [v for v in res.verdicts if v.check_id.startswith("integrity.saturation")]
    assert sat and all(v.status == "pass" for v in sat), [(v.check_id, v.value) for v in sat if v.status != "pass"]
