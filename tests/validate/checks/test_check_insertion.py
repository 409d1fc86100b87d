"""Insertion axis (N1-N5) on synthetic master/slave z and forces with known ratios."""

import numpy as np
import pytest
import vruns as runs
from vruns import verdicts_of

from mrlab.signals import RunSignals
from mrlab.validate import validate_run


def test_motion_ratio_and_small_steps_pass(spec):
    g = verdicts_of(validate_run(runs.insertion_steps_run(ratio=0.98), spec), "insertion_motion")
    assert g["motion_ratio"].value == pytest.approx(0.98, abs=1e-3)  # exact scaling, fit on holds
    assert g["small_step_loss"].value == pytest.approx(0.02, abs=1e-3)
    assert g["small_step_loss"].details["n_steps"] == 40  # 20 up, 20 down
    assert g["motion_ratio"].status == g["small_step_loss"].status == "pass"
    assert g["bandwidth"].status == "not_applicable" and "cmd_z" in g["bandwidth"].reason


def test_small_step_loss_reports_the_lost_motion_at_the_reversal(spec):
    # a slave with 0.3 mm of play (a dead zone: it follows only once the master has taken it
    # up) loses the first 0.2 mm step after the reversal and half the next, nothing else
    run = runs.insertion_steps_run(ratio=1.0)
    m = run.signal("master_z")[1]
    play = 0.3e-3
    s = np.empty_like(m)
    s[0] = m[0]
    for i in range(1, m.size):
        s[i] = min(max(s[i - 1], m[i] - play / 2), m[i] + play / 2)
    t = run.signal("master_z")[0]
    g = verdicts_of(validate_run(RunSignals.from_flat(t, {"master_z": m, "slave_z": s}, metadata=run.metadata), spec),
                    "insertion_motion")
    d = g["small_step_loss"].details
    assert d["n_reversals"] == 1 and d["n_steps"] == 40
    assert d["lost_motion_m"] == pytest.approx(play, abs=0.02e-3)
    assert g["small_step_loss"].value == pytest.approx(1.5 / 40, abs=0.005)  # 1 + 0.5 steps of 40 lost


def test_lossy_insertion_fails(spec):
    g = verdicts_of(validate_run(runs.insertion_steps_run(ratio=0.9), spec), "insertion_motion")
    assert g["small_step_loss"].value == pytest.approx(0.10, abs=1e-3)
    assert g["small_step_loss"].status == "fail" and g["motion_ratio"].status == "fail"


def test_insertion_bandwidth_through_15ft_line(spec):
    g = verdicts_of(validate_run(runs.insertion_bandwidth_run(pole_hz=2.5), spec), "insertion_motion")
    assert g["bandwidth"].value == pytest.approx(2.5, rel=0.10)
    assert g["bandwidth"].status == "pass"
    assert g["motion_ratio"].status == "not_applicable"  # no master_z in this run
    slow = verdicts_of(validate_run(runs.insertion_bandwidth_run(pole_hz=1.5), spec), "insertion_motion")
    assert slow["bandwidth"].status == "fail"


def test_insertion_bandwidth_other_line_length_inconclusive(spec):
    for tubing in (13.7, None):
        g = verdicts_of(validate_run(runs.insertion_bandwidth_run(tubing_m=tubing), spec), "insertion_motion")
        assert g["bandwidth"].status == "inconclusive" and "m line" in g["bandwidth"].reason
        assert g["bandwidth"].value == pytest.approx(2.25, rel=0.10)  # still measured and reported


def test_force_transparency_push_pull(spec):
    g = verdicts_of(validate_run(runs.insertion_force_run(push=0.9, pull=0.88), spec), "insertion_force")
    assert g["transparency_push"].value == pytest.approx(0.9, abs=1e-6)
    assert g["transparency_pull"].value == pytest.approx(0.88, abs=1e-6)
    assert g["transparency_push"].status == g["transparency_pull"].status == g["sensitivity"].status == "pass"
    assert "transparency_push_long_line" not in g  # 6 m line: the short-line rule applies


def test_force_transparency_fails_and_long_line_rule(spec):
    g = verdicts_of(validate_run(runs.insertion_force_run(push=0.7, pull=0.7), spec), "insertion_force")
    assert g["transparency_push"].status == g["transparency_pull"].status == "fail"
    long = verdicts_of(validate_run(runs.insertion_force_run(push=0.7, pull=0.7, tubing_m=13.7), spec), "insertion_force")
    assert long["transparency_push_long_line"].status == "pass"  # 30 % loss allowed over 30 ft
    assert "transparency_push" not in long


def test_force_without_line_length_is_inconclusive(spec):
    g = verdicts_of(validate_run(runs.insertion_force_run(tubing_m=None), spec), "insertion_force")
    assert g["transparency_push"].status == "inconclusive" and "tubing_length_m" in g["transparency_push"].reason
    assert g["transparency_push"].value == pytest.approx(0.9, abs=1e-6)


def test_friction_kills_sensitivity(spec):
    g = verdicts_of(validate_run(runs.insertion_force_run(friction_n=0.45), spec), "insertion_force")
    assert g["sensitivity"].status == "fail"


def test_small_steps_count_only_where_the_slave_holds(spec):
    """A master that moves 0.15 mm between holds while something else swings the slave by
    2 mm (the motor master's N2 chirp pushing back on the operator's hand) makes no small
    steps: the loss stays that of the real steps, the others are counted apart."""
    base = runs.insertion_steps_run(ratio=0.98)
    t0, m0 = base.signal("master_z")
    _, s0 = base.signal("slave_z")
    rate = 500.0
    t1 = np.arange(0, 12, 1 / rate)
    hold = np.floor(t1 / 1.5) % 2  # master: 0 / 0.15 mm holds of 1.5 s
    m1 = m0[-1] + 3e-3 + 0.15e-3 * hold  # a big move first: the last real hold ends
    s1 = s0[-1] + 2e-3 * np.sin(2 * np.pi * 0.9 * t1)  # the slave driven by the other master
    t = np.r_[t0, t0[-1] + 1 / rate + t1]
    run = RunSignals.from_flat(t, {"master_z": np.r_[m0, m1], "slave_z": np.r_[s0, s1]}, metadata={"kind": "insertion_steps"})
    g = verdicts_of(validate_run(run, spec), "insertion_motion")
    assert g["small_step_loss"].value == pytest.approx(0.02, abs=1e-3)
    assert g["small_step_loss"].details["n_steps"] == 40
    assert g["small_step_loss"].details["n_slave_moving"] >= 5
    # without the gate the drifting holds would count, each with a loss far from 2 %
    assert g["small_step_loss"].status == "pass"
