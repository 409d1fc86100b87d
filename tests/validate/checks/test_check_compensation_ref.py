"""C3/C4 against logged reference angles (imu_theta_ref, imu_phi_ref); FK of the master
only when no reference is logged. Known truth: measured = reference + an error of known
rms before and after the switch."""

import numpy as np
import pytest
from vruns import verdicts_of

from mrlab.signals import RunSignals
from mrlab.validate import validate_run

D = np.pi / 180


def ref_log(*, ol_deg=(3.81, 2.19), cl_deg=(2.95, 1.17), t_on=57.0, dur=120.0, rate=100.0, with_ref=True,
            meta_switch=True, seed=0) -> RunSignals:
    """Reference angles (a slow sweep) and IMU = reference + error; the error's shape is
    random noise scaled to exactly the given rms in each window (known truth)."""
    t = np.arange(0, dur, 1 / rate)
    rt = 0.2 * np.sin(2 * np.pi * 0.05 * t)
    rp = 0.4 + 0.1 * np.sin(2 * np.pi * 0.03 * t + 1)
    rng = np.random.default_rng(seed)
    cols = {}
    for name, ref, (o, c) in (("theta", rt, (ol_deg[0], cl_deg[0])), ("phi", rp, (ol_deg[1], cl_deg[1]))):
        e = rng.normal(size=t.size)
        ol, cl = t < t_on, t >= t_on + 1.0  # closed window after the 1 s settle (spec)
        e[ol] *= o * D / np.sqrt(np.mean(e[ol] ** 2))
        e[cl] *= c * D / np.sqrt(np.mean(e[cl] ** 2))
        cols[f"imu_{name}"] = ref + e
        if with_ref:
            cols[f"imu_{name}_ref"] = ref
    md = {"kind": "angle_compensation"}
    if meta_switch:
        md["angle_feedback_on_s"] = str(t_on)
    return RunSignals.from_flat(t, cols, metadata=md)


def test_logged_reference_rms_exact(spec2):
    g = verdicts_of(validate_run(ref_log(), spec2), "angle_compensation")
    assert g["theta_rms_closed"].value == pytest.approx(2.95 * D, rel=1e-9)
    assert g["phi_rms_closed"].value == pytest.approx(1.17 * D, rel=1e-9)
    assert g["theta_improvement"].value == pytest.approx(1 - 2.95 / 3.81, rel=1e-6)
    assert g["theta_rms_closed"].details["reference"].startswith("logged")
    assert g["theta_rms_closed"].details["switch_source"] == "metadata angle_feedback_on_s"
    assert all(v.status == "pass" for v in g.values() if "max" not in v.check_id)


@pytest.mark.parametrize("ol, cl", [((3.0, 2.0), (2.0, 1.0)), ((1.0, 0.5), (0.8, 0.4)), ((6.0, 4.0), (1.5, 0.9))])
def test_rms_within_5_percent_over_a_grid(spec2, ol, cl):
    g = verdicts_of(validate_run(ref_log(ol_deg=ol, cl_deg=cl, seed=3), spec2), "angle_compensation")
    assert g["theta_rms_closed"].value == pytest.approx(cl[0] * D, rel=0.05)
    assert g["phi_rms_closed"].value == pytest.approx(cl[1] * D, rel=0.05)
    assert g["theta_rms_closed"].details["open_rms_rad"] == pytest.approx(ol[0] * D, rel=0.05)


def test_worse_closed_loop_fails(spec2):
    g = verdicts_of(validate_run(ref_log(ol_deg=(2.0, 1.0), cl_deg=(3.0, 1.5)), spec2), "angle_compensation")
    assert g["theta_improvement"].status == "fail" and g["phi_improvement"].status == "fail"


def test_no_reference_and_no_master_is_not_applicable(spec2):
    g = verdicts_of(validate_run(ref_log(with_ref=False), spec2), "angle_compensation")
    assert all(v.status == "not_applicable" and "imu_theta_ref" in v.reason and "master_q1" in v.reason
               for v in g.values())


def test_no_switch_time_is_inconclusive(spec2):
    g = verdicts_of(validate_run(ref_log(meta_switch=False), spec2), "angle_compensation")
    assert all(v.status == "inconclusive" and "switch time unknown" in v.reason for v in g.values())


def test_reference_with_gaps_is_inconclusive_not_pass(spec2):
    run = ref_log()
    col = run.topics["/needle/imu"].columns["theta_ref_rad"]
    col[7000:9000] = np.nan  # 20 s of the closed loop window without a reference
    g = verdicts_of(validate_run(run, spec2), "angle_compensation")
    assert g["theta_rms_closed"].status == "inconclusive" and "finite" in g["theta_rms_closed"].reason
    assert g["phi_rms_closed"].status == "pass"
