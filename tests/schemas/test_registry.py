"""The channel registry: compiled schemas are current, units are stated, layouts round-trip."""

from __future__ import annotations

import re

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.schemas import registry
from mrlab.schemas.compile import compile_descriptor_set
from mrlab.schemas.paths import COMPILED, SCHEMAS_DIR


def test_compiled_descriptor_set_is_current():
    assert compile_descriptor_set() == COMPILED.read_bytes(), (
        "schemas/mrlab.binpb is stale: run `python -m mrlab.schemas.compile`"
    )


def test_every_mrlab_field_states_its_unit_and_agrees_with_its_name():
    pattern = re.compile(r"^\s*(?:repeated\s+)?\w+\s+(\w+)\s*=\s*\d+;\s*//\s*(.*)$")
    for proto in (SCHEMAS_DIR / "mrlab").glob("*.proto"):
        for line in proto.read_text().splitlines():
            m = pattern.match(line)
            if not m:
                continue
            name, comment = m.groups()
            reg_unit = re.search(r"unit: (\S+?)[.,]?(\s|$)", comment)
            if name.endswith(("_m", "_pa", "_n", "_rad", "_s", "_pct")):
                assert reg_unit, f"{proto.name}:{name} has no 'unit:' comment"
                suffix = name.rsplit("_", 1)[1]
                assert reg_unit.group(1).lower().startswith(suffix), f"{proto.name}:{name} says {comment!r}"


def test_sample_topics_have_fixed_layouts_and_unique_signals():
    reg = registry()
    for topic in ["/slave/actuators", "/lines/pressure", "/needle/imu", "/controller/state"]:
        assert reg.spec(topic).fixed
    assert not reg.spec("/events").fixed
    assert reg.signals["slave_q1"][0].topic == "/slave/actuators"
    assert reg.signals["line1"][1].unit == "pa"
    assert reg.signals["imu_qw"][1].unit == "1"


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=False), st.floats(allow_nan=False), st.floats(allow_nan=False)), min_size=1, max_size=50))
def test_fixed_layout_encodes_what_protobuf_decodes(rows):
    reg = registry()
    spec = reg.spec("/slave/actuators")
    arr = np.array(rows, dtype=np.float64)
    enc = spec.encode_columns({"q1_m": arr[:, 0], "q2_m": arr[:, 1], "z_m": arr[:, 2]}, len(rows))
    cls = reg.message_class(spec.message)
    for i, row in enumerate(rows):
        msg = cls.FromString(enc[i].tobytes())
        assert (msg.q1_m, msg.q2_m, msg.z_m) == row
    back = spec.decode_fixed(enc)
    np.testing.assert_array_equal(back["q1_m"], arr[:, 0])


def test_schema_data_is_self_contained():
    from google.protobuf import descriptor_pb2

    fds = descriptor_pb2.FileDescriptorSet.FromString(registry().schema_data("foxglove.RawImage"))
    names = [f.name for f in fds.file]
    assert names == ["google/protobuf/timestamp.proto", "foxglove/RawImage.proto"]
