"""ScanSummary mirrors the proto; RawImage fields round-trip the pixels."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mrlab.scan.series import analyse_scan
from mrlab.scan.summary import ScanSummary, raw_image_fields, summarise
from tests.scan.scan_synth import ellipse_coverage, magnitude_image, series


def test_summary_fields_match_the_proto():
    from mrlab.schemas.registry import registry
    cls = registry().message_class("mrlab.ScanSummary")
    proto_fields = [f.name for f in cls.DESCRIPTOR.fields]
    # every field but the last, the evidence the checks read (`scan.evidence`, added by scan_messages)
    assert [f.name for f in dataclasses.fields(ScanSummary)] + ["evidence"] == proto_fields


def test_summary_of_baseline_and_robot():
    rng = np.random.default_rng(5)
    cov = ellipse_coverage(256, (128, 128), (95, 95))
    s = [series(magnitude_image(cov, 1000, 10, rng), f"s{i}", number=i) for i in (1, 2)]
    base = analyse_scan(s, "baseline")
    robot = analyse_scan(s, "bedside")
    sb, sr = summarise(base), summarise(robot, base)
    assert sb.method == "subtraction" and math.isnan(sb.snr_change_pct) and math.isnan(sb.distortion_axial_pct)
    assert sr.snr_change_pct == pytest.approx(0.0) and sr.distortion_sagittal_pct == pytest.approx(0.0)
    assert sr.snr == pytest.approx(100, rel=0.05) and sr.tr_s == 0.5 and sr.pixel_spacing_m == 0.98e-3
    from mrlab.schemas.registry import registry
    msg = registry().message_class("mrlab.ScanSummary")(**sr.as_dict())
    assert msg.snr == pytest.approx(sr.snr)
    with pytest.raises(ValueError, match="method"):
        summarise(base, method="nonsense")


@settings(max_examples=50, deadline=None)
@given(arrays(np.uint16, st.tuples(st.integers(1, 16), st.integers(1, 16))))
def test_mono16_round_trip(a):
    f = raw_image_fields(a)
    assert f["encoding"] == "mono16" and f["step"] == 2 * a.shape[1]
    back = np.frombuffer(f["data"], "<u2").reshape(f["height"], f["width"])
    assert np.array_equal(back, a)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 16), st.integers(1, 16)),
              elements=st.floats(-1e6, 1e6, allow_nan=False)))
def test_32fc1_round_trip(a):
    f = raw_image_fields(a)
    assert f["encoding"] == "32FC1" and f["step"] == 4 * a.shape[1]
    back = np.frombuffer(f["data"], "<f4").reshape(f["height"], f["width"])
    assert np.array_equal(back, a.astype("<f4"))  # float32 is the encoding: exact to its rounding


def test_raw_image_choices_and_failures():
    assert raw_image_fields(np.array([[-1, 2]], dtype=np.int16))["encoding"] == "32FC1"  # negative: not mono16
    assert raw_image_fields(np.array([[1, 2]], dtype=np.int16))["encoding"] == "mono16"
    with pytest.raises(ValueError, match="2-D"):
        raw_image_fields(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="finite"):
        raw_image_fields(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="integer or float"):
        raw_image_fields(np.array([["a"]]))
    from mrlab.schemas.registry import registry
    msg = registry().message_class("foxglove.RawImage")(**raw_image_fields(np.ones((3, 4), np.uint16)))
    assert (msg.width, msg.height, msg.step) == (4, 3, 8)


def test_scan_messages_build_the_registered_messages():
    from mrlab.scan.summary import scan_messages
    from mrlab.schemas.registry import registry
    rng = np.random.default_rng(6)
    cov = ellipse_coverage(256, (128, 128), (95, 95))
    s = [series(magnitude_image(cov, 1000, 10, rng).astype(np.uint16), f"s{i}", number=i) for i in (1, 2)]
    a = analyse_scan(s, "in_bore")
    msgs = scan_messages(a, fallback_t0_ns=10**18)
    assert [m[0] for m in msgs] == ["/scanner/image", "/scanner/image", "/scanner/summary"]
    assert [m[1] for m in msgs] == [10**18, 10**18 + 10**6, 10**18 + 10**6]  # no acquisition time: fallback
    reg = registry()
    img = reg.message_class("foxglove.RawImage")(**msgs[0][2])
    assert (img.width, img.height, img.encoding) == (256, 256, "mono16")
    assert np.array_equal(np.frombuffer(img.data, "<u2").reshape(256, 256), s[0].images[0].pixels)
    summ = reg.message_class("mrlab.ScanSummary")(**msgs[2][2])
    assert summ.configuration == "in_bore" and summ.method == "subtraction" and math.isnan(summ.snr_change_pct)
