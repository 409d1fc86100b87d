"""Pure pieces of the engine: the deadline ticker, the ring buffer, the mode law."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrlab.devices import safety
from mrlab.devices.modes import ModeController, Reference
from mrlab.devices.port import DeviceCommand
from mrlab.session.messages import ModeSpec
from mrlab.session.recorder import COLUMNS, SampleRing
from mrlab.session.ticker import Ticker
from mrlab.sim.control import AngleCompensation


def test_ticker_keeps_the_period_and_measures_lateness():
    tick = Ticker(500.0)
    tick.start()
    starts = []
    for _ in range(100):
        k, t_ns = tick.wait()
        starts.append(time.perf_counter_ns() - tick._t0)
        tick.done()
    st_ = tick.stats()
    assert st_.cycles == 100
    # deadlines are k * 2 ms exactly; a cycle never starts before its deadline
    assert all(s >= k * 2_000_000 for k, s in enumerate(starts))
    assert st_.late_p50_s < 1e-3  # loose: a loaded CI machine still starts within 1 ms mostly


def test_ticker_counts_overruns_and_skips_missed_deadlines():
    tick = Ticker(1000.0)
    tick.start()
    ks = []
    for i in range(20):
        k, _ = tick.wait()
        ks.append(k)
        if i == 5:
            time.sleep(0.0035)  # 3.5 ms of work in a 1 ms cycle
        tick.done()
    st_ = tick.stats()
    assert st_.overruns >= 1 and st_.skipped >= 2
    assert ks[6] - ks[5] >= 3  # the missed deadlines were skipped, not run in a burst
    assert st_.work_p99_s > 1e-3  # the 3.5 ms cycle is 1 of 20: above the 99th percentile line
    with pytest.raises(ValueError, match="rate_hz"):
        Ticker(0)


@given(st.integers(2, 64), st.lists(st.integers(1, 40), min_size=1, max_size=30))
def test_ring_read_returns_the_last_rows_in_order(capacity, pushes):
    ring = SampleRing(capacity)
    total = 0
    for n in pushes:
        for _ in range(n):
            ring.push(total, [float(total)] * len(COLUMNS))
            total += 1
    t, v, a = ring.read(0, ring.count)
    assert a == max(0, total - capacity + 1)  # the oldest row may be mid-overwrite: dropped
    assert t.tolist() == list(range(a, total))
    assert np.all(v[:, 0] == t)


def controller(mode: ModeSpec, ref: Reference, **kw) -> ModeController:
    return ModeController(mode, safety.Limits(), ref, rate_hz=1000.0, emit=lambda *a: None, **kw)


def test_manual_mode_sends_the_reference_to_the_human_and_holds_the_motor():
    ref = Reference(n=3, master=[[0.001, 0.002, 0.003], None, [0.0, 0.0, 0.0]])
    c = controller(ModeSpec(mode="manual"), ref)
    cmd = DeviceCommand()
    out = []
    for k in range(4):
        c.step(k, k * 1e-3, 1e-3, {}, cmd)
        out.append((cmd.human_q1_m, cmd.q1_m, cmd.human_q2_m))
    assert [o[0] for o in out] == [0.001, 0.002, 0.003, 0.003]  # held at its last value
    assert all(o[1] == 0.0 for o in out)
    assert all(math.isnan(o[2]) for o in out)  # no reference on q2: the human does not move


def test_digital_mode_slews_the_motor_along_the_reference():
    ref = Reference(n=2, master=[[0.0, 0.010], None, None])  # a 10 mm step
    c = controller(ModeSpec(mode="digital"), ref)
    cmd = DeviceCommand()
    for k in range(3):
        c.step(k, k * 1e-3, 1e-3, {}, cmd)
    # the step goes through the 60 mm/s velocity limit: 0.06 mm per cycle
    assert cmd.q1_m == pytest.approx(2 * 0.06e-3)
    assert math.isnan(cmd.human_q1_m)


class LinearKin:
    """theta = 2 q1, phi = 4 q2: J = diag(2, 4)."""

    def angles_and_jacobian(self, q1, q2):
        return (2 * q1, 4 * q2), np.array([[2.0, 0.0], [0.0, 4.0]])


def test_angle_feedback_maps_the_pi_output_through_the_inverse_jacobian():
    af = AngleCompensation(LinearKin(), kp=0.5, ki_hz=2.0, limit_rad=1.0)
    # reference angles 0.1, 0.2 at q = (0.05, 0.05); measured 0.0, 0.0 -> e = (0.1, 0.2)
    dq = af.update(0.01, (0.05, 0.05), None, 0.0, 0.0)
    # u = kp e + ki e dt = (0.05 + 0.002, 0.1 + 0.004); dq = u / (2, 4)
    assert dq == pytest.approx((0.052 / 2, 0.104 / 4), rel=1e-12)
    # a wrapped azimuth: measured -pi + 0.05 against reference pi - 0.05 is an error of -0.1
    af.reset()
    dq = af.update(0.01, (0.0, 0.0), (math.pi - 0.05, 0.0), -math.pi + 0.05, 0.0)
    assert dq[0] == pytest.approx((0.5 * -0.1 + 2.0 * -0.1 * 0.01) / 2, rel=1e-9)


def test_virtual_fixture_latches_on_the_filtered_crossing_and_clears():
    """The detector low-passes each line (50 Hz, sim.control.FAULT_FILTER_HZ): one sample
    over sigma is a spike, not a fault; a pressure held at 3.1 psi faults once the filtered
    value crosses 3 psi (ln(31) / (2 pi 50 Hz) = 11 ms later)."""
    from mrlab.units import PSI_PA

    events = []
    c = ModeController(ModeSpec(mode="collaborative", collaborative={"virtual_fixture": True}), safety.Limits(),
                       Reference(n=1), rate_hz=1000.0, emit=lambda *a: events.append(a))  # fmt: skip
    cmd = DeviceCommand()
    c.step(0, 0.0, 1e-3, {"line1": 2.9 * PSI_PA, "line2": -2.9 * PSI_PA}, cmd)
    assert cmd.pressure_loop == 0 and not events  # below sigma = 3 psi: nothing
    c.step(1, 1e-3, 1e-3, {"line2": -5.0 * PSI_PA}, cmd)  # a 1-sample spike
    c.step(2, 2e-3, 1e-3, {"line2": 0.0}, cmd)
    assert cmd.pressure_loop == 0 and not events
    c.monitor.reset()
    k = 2
    while not events:
        k += 1
        c.step(k, k * 1e-3, 1e-3, {"line2": -3.1 * PSI_PA, "motor_q2": 0.001}, cmd)
        assert k < 100
    assert (k - 2) * 1e-3 == pytest.approx(np.log(31) / (2 * np.pi * 50), abs=1.5e-3)
    assert cmd.pressure_loop == 0b111 and c.fault == 0b010 and events[0][0] == "fault"
    assert (cmd.line1_pa, cmd.line2_pa, cmd.line3_pa) == (0.0, 0.0, 0.0)
    c.step(k + 1, (k + 1) * 1e-3, 1e-3, {"line2": 0.0, "motor_q2": 0.002}, cmd)
    assert cmd.pressure_loop == 0b111  # latched
    c.clear_fault()
    c.step(k + 2, (k + 2) * 1e-3, 1e-3, {"motor_q2": 0.002}, cmd)
    assert cmd.pressure_loop == 0 and cmd.q2_m == pytest.approx(0.002)  # bumpless: from where it is


def test_superposed_part_bypasses_the_slew_limiter_on_z_only():
    """z (insertion servo a 4 Hz low-pass, N2): the protocol's motor column is added after
    the slew limiter, so a 20 Hz oscillation reaches the device as checked; q1 (no servo
    credit): the same column is gross motion through the slew limiter. Clamped to the stroke."""
    n = 50
    osc = [0.006 * math.sin(2 * math.pi * 20 * k * 1e-3) for k in range(n)]
    ref = Reference(n=n, assist=[osc, None, osc])
    c = controller(ModeSpec(mode="collaborative"), ref)
    c.set_target(2, 0.0, 0.01)  # an operator target at 10 mm/s: the gross slew rate on z
    cmd = DeviceCommand()
    zs, q1s = [], []
    for k in range(n):
        c.step(k, k * 1e-3, 1e-3, {}, cmd)
        zs.append(cmd.z_m)
        q1s.append(cmd.q1_m)
    assert zs == pytest.approx(osc, abs=1e-15)  # the oscillation as it is
    assert np.max(np.abs(np.diff(q1s))) <= 0.060e-3 * (1 + 1e-12)  # q1: at most 60 mm/s
    assert max(q1s) < 0.003
    c.hold = True  # held: the superposed part is dropped, the gross setpoint stays
    c.step(n, n * 1e-3, 1e-3, {}, cmd)
    assert cmd.z_m == 0.0
    near = Reference(n=1, assist=[None, None, [0.004]])
    c = controller(ModeSpec(mode="collaborative"), near)
    c.set_target(2, 0.044, 1.0)
    for k in range(100):
        c.step(k, k * 1e-3, 1e-3, {}, cmd)
    assert cmd.z_m == 0.045  # gross 44 mm + 4 mm superposed, clamped to the 45 mm stroke


def test_tubing_length_takes_the_whole_g4_range():
    from pydantic import ValidationError

    from mrlab.session.messages import SessionRequest
    from mrlab.units import FT_M

    for ft in (15, 40, 45):  # G4: 15-45 ft (15 ft = 4.572 m, N2's line)
        assert SessionRequest(tubing_length_m=ft * FT_M).tubing_length_m == pytest.approx(ft * FT_M)
    for ft in (14.9, 45.1):
        with pytest.raises(ValidationError, match="tubing_length_m"):
            SessionRequest(tubing_length_m=ft * FT_M)
