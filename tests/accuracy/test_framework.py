"""The accuracy suite's own parts: physics models against closed forms, the rig CSV edge
round trip (units, order, time units), the registry and the report."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.accuracy import Case, Expect, all_cases, evaluate, kind_modules, physics
from mrlab.accuracy.report import render
from mrlab.accuracy.rigcsv import run_from_upload, write_csv
from mrlab.validate import CHECKS


def test_line_step_response_matches_closed_form():
    t = np.arange(0, 5, 1e-3)
    line = physics.Line(pole_hz=1.5, delay_s=0.137, gain=0.8)
    y = line.simulate(t, lambda tq: (tq >= 1.0).astype(float))
    tau = 1 / (2 * np.pi * 1.5)
    te = t - 1.0 - 0.137
    want = np.where(te > 0, 0.8 * (1 - np.exp(-np.clip(te, 0, None) / tau)), 0.0)
    assert np.max(np.abs(y - want)) < 2e-3  # the step is not piecewise linear on the grid


def test_line_sine_gain_and_phase_match_its_response():
    t = np.arange(0, 40, 1 / 500)
    line = physics.Line(pole_hz=0.7, delay_s=0.21, resonance_hz=6.0, damping=0.4)
    f = 0.9
    y = line.simulate(t, lambda tq: np.sin(2 * np.pi * f * tq))
    h = line.response(np.array([f]))[0]
    k = t > 20
    want = np.abs(h) * np.sin(2 * np.pi * f * t + np.angle(h))
    assert np.max(np.abs(y[k] - want[k])) < 1e-4
    assert physics.Line(2.0, 0.0).bandwidth_hz() == pytest.approx(2.0, rel=1e-3)


def test_play_takes_up_its_width_at_a_reversal_and_scales_by_direction():
    x = np.r_[np.linspace(0, 10, 101), np.linspace(10, 0, 101)[1:]]
    y = physics.play(x, 2.0, gain_up=1.0, gain_down=0.5)
    assert y[100] - y[0] == pytest.approx(10.0)
    assert y[100] == y[120]  # 2 units of reversal travel: still in the play
    assert y[100] - y[-1] == pytest.approx(0.5 * 8.0)


def test_rig_csv_round_trip_in_any_units_and_order():
    rng = np.random.default_rng(3)
    t = np.arange(0, 2, 1 / 250)
    cols = {"master_q1": 1e-3 * np.sin(t), "slave_q1": 2e-3 * np.cos(t), "line1": 5e3 + 0 * t}
    si = {"master_q1": "m", "slave_q1": "m", "line1": "pa"}
    heads = set()
    for _ in range(6):
        data = write_csv(t, cols, rng=rng, si_units=si)
        heads.add(data.split(b"\n", 1)[0])
        run = run_from_upload(data, "x.csv", {"kind": "chirp", "tubing_length_m": 12.192})
        for name, want in cols.items():
            tt, got = run.signal(name)
            assert np.allclose(got, want, rtol=1e-9, atol=1e-12)
            assert np.allclose(tt, t, atol=1e-9)
        assert run.metadata["kind"] == "chirp" and float(run.metadata["tubing_length_m"]) == 12.192
    assert len(heads) > 3  # units and orders really vary


def test_registry_cases_are_unique_and_name_real_verdicts():
    cases = all_cases()
    assert len({c.name for c in cases}) == len(cases)
    for c in cases:
        for cid in [*c.truth, *c.status, *c.must_not_pass]:
            group, name = cid.split("@", 1)[0].split(".", 1)  # per-topic ids: integrity.jitter@/topic
            assert group in CHECKS and name in CHECKS[group].verdicts, (c.name, cid)
    assert kind_modules()
    quick = all_cases(quick_only=True)
    assert quick and len(quick) < len(cases)
    assert any(c.must_not_pass for c in quick)


def test_report_states_bias_spread_and_must_not_pass():
    cases = {c.name: c for c in all_cases(quick_only=True)}
    picked = [cases["staircase-019-dz2.5-g0.945-0.975-n1"], cases["flat-as-staircase"]]
    outs = [evaluate(c) for c in picked]
    text = render(outs, command="test", spec_version="vX", grid="test")
    assert "| `motion_transmission.dead_zone` |" in text
    assert "## Inputs that must not pass" in text and "flat-as-staircase" in text
    assert "[accuracy-mr.md](accuracy-mr.md)" in text  # the MR section lives beside it
    assert Expect(1.0, rel_tol=0.05).within(1.04) and not Expect(1.0, rel_tol=0.05).within(1.06)
    assert not Expect(0.0, abs_tol=0.01).within(float("nan"))
    assert isinstance(picked[0], Case)
