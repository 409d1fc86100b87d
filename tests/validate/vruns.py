"""Synthetic runs (RunSignals) with known answers, one builder per experiment kind."""

from __future__ import annotations

import numpy as np
import vsynth as synth
from scipy import signal as sps

from mrlab.signals import RunSignals
from mrlab.units import PSI_PA

A_S = 4.1e-4


def staircase_run(*, dead_zone_m=2.5e-3, settle_psi=2.3, peak_psi=5.0, noise_m=1e-5, rate_hz=1000.0,
                  kind: str | None = "staircase", seed=0) -> RunSignals:
    """40 x 1 mm up and down on q1; slave = backlash(dead_zone) behind a 5 Hz pole and 0.1 s
    delay; line1 jumps to peak_psi at each step and settles to settle_psi."""
    t, m = synth.staircase(rate_hz, step_m=1e-3, n_steps=40, hold_s=1.0, ramp_s=0.1)
    s = synth.first_order_delay(synth.backlash(m, dead_zone_m), rate_hz, 5.0, 0.1)
    rng = np.random.default_rng(seed)
    s = s + rng.normal(0, noise_m, t.size)
    # pressure: after each master move, a transient from peak to settled, signed by direction
    v = np.gradient(m, t)
    moving = np.abs(v) > 1e-4
    last_move = np.maximum.accumulate(np.where(moving, np.arange(t.size), 0))
    direction = np.sign(v[last_move])
    since = t - t[last_move]
    p = direction * (settle_psi + (peak_psi - settle_psi) * np.exp(-since / 0.15)) * PSI_PA
    p = p + rng.normal(0, 0.05 * PSI_PA, t.size)
    meta = {"kind": kind} if kind else {}
    return RunSignals.from_flat(t, {"master_q1": m, "slave_q1": s, "master_q2": np.zeros_like(t),
                                    "slave_q2": np.zeros_like(t), "line1": p}, metadata=meta)


def trapezoid_run(*, pole_hz=5.0, delay_s=0.1, rate_hz=1000.0, dur_s=60.0, kind="trapezoid") -> RunSignals:
    t = np.arange(0, dur_s, 1 / rate_hz)
    m = synth.trapezoid(t, pk_pk=0.03, period_s=5.0)
    s = synth.first_order_delay(m, rate_hz, pole_hz, delay_s)
    meta = {"kind": kind} if kind else {}
    return RunSignals.from_flat(t, {"master_q1": m, "slave_q1": s, "line1": (s - m) * 1e6}, metadata=meta)


def chirp_run(*, pole_hz=1.0, delay_s=0.1, noise_m=1e-4, rate_hz=200.0, dur_s=200.0, kind="chirp",
              output_noise_only=False, seed=0) -> RunSignals:
    t = np.arange(0, dur_s, 1 / rate_hz)
    m = synth.chirp(t, 0.05, 1.5, 0.01)
    s = synth.first_order_delay(m, rate_hz, pole_hz, delay_s)
    rng = np.random.default_rng(seed)
    if output_noise_only:
        s = rng.normal(0, 0.01, t.size)
    else:
        s = s + rng.normal(0, noise_m, t.size)
    meta = {"kind": kind} if kind else {}
    return RunSignals.from_flat(t, {"master_q1": m, "slave_q1": s}, metadata=meta)


def insertion_steps_run(*, ratio=0.98, n_steps=20, rate_hz=500.0, kind="insertion_steps", cmd=None,
                        tubing_m: float | None = None) -> RunSignals:
    """Master z: a +-40 mm sweep, then 0.2 mm steps; slave z = ratio * master."""
    t1 = np.arange(0, 8, 1 / rate_hz)
    sweep = 0.04 * np.sin(2 * np.pi * t1 / 8)
    _, stairs = synth.staircase(rate_hz, step_m=0.2e-3, n_steps=n_steps, hold_s=0.6, ramp_s=0.05)
    m = np.r_[sweep, stairs]
    t = np.arange(m.size) / rate_hz
    cols = {"master_z": m, "slave_z": ratio * m}
    meta = {"kind": kind} if kind else {}
    if tubing_m is not None:
        meta["tubing_length_m"] = str(tubing_m)
    return RunSignals.from_flat(t, cols, metadata=meta)


def insertion_bandwidth_run(*, pole_hz=2.25, delay_s=0.02, rate_hz=500.0, dur_s=120.0, tubing_m=4.572,
                            seed=0) -> RunSignals:
    """cmd_z broadband (band-limited noise, 8 Hz), slave_z through a pole and delay."""
    t = np.arange(0, dur_s, 1 / rate_hz)
    b, a = sps.butter(2, 8.0, fs=rate_hz)
    cmd = 2e-3 * sps.lfilter(b, a, np.random.default_rng(seed).normal(size=t.size))
    z = synth.first_order_delay(cmd, rate_hz, pole_hz, delay_s)
    meta = {"kind": "insertion_steps"}
    if tubing_m is not None:
        meta["tubing_length_m"] = str(tubing_m)
    return RunSignals.from_flat(t, {"cmd_z": cmd, "slave_z": z}, metadata=meta)


def insertion_force_run(*, push=0.9, pull=0.88, friction_n=0.0, tubing_m: float | None = 6.0, rate_hz=500.0,
                        kind="insertion_force") -> RunSignals:
    """Master force: triangle sweeps +-2 N; needle force = ratio * (|F| - friction)+ by sign."""
    t = np.arange(0, 40, 1 / rate_hz)
    fm = 2.0 * sps.sawtooth(2 * np.pi * t / 10, width=0.5)
    mag = np.maximum(np.abs(fm) - friction_n, 0.0)
    fs = np.where(fm >= 0, push, pull) * np.sign(fm) * mag
    z = np.cumsum(fm) / rate_hz * 1e-5  # against a load cell: z barely moves
    meta = {"kind": kind} if kind else {}
    if tubing_m is not None:
        meta["tubing_length_m"] = str(tubing_m)
    return RunSignals.from_flat(t, {"master_force": fm, "needle_force": fs, "master_z": z, "slave_z": z},
                                metadata=meta)


def penetration_run(*, peak_n=1.97, assist_hz=0.0, assist_amp_n=0.0, rate_hz=1000.0, kind="penetration",
                    deflection=True) -> RunSignals:
    """Needle advancing at 45 mm/s: load rises linearly from contact (t=1 s) to the peak
    at puncture (t=2 s), then drops to 0.2 N; a motor oscillation adds a zero-mean ripple."""
    t = np.arange(0, 3, 1 / rate_hz)
    f = np.where(t < 1, 0.0, np.where(t < 2, peak_n * (t - 1), 0.2))
    f = f + np.where((t >= 1) & (t < 2), assist_amp_n * np.sin(2 * np.pi * assist_hz * t), 0.0)
    z = 0.045 * t
    motor = 0.3e-3 * np.sin(2 * np.pi * assist_hz * t) if assist_hz else np.zeros_like(t)
    cols = {"needle_force": f, "line3": f / 0.675e-4, "master_z": z, "slave_z": z + motor, "motor_z": motor}
    if deflection:
        cols["needle_deflection"] = f * 1e-3
    meta = {"kind": kind} if kind else {}
    return RunSignals.from_flat(t, cols, metadata=meta)


def penetration_trials_run(trials, *, trial_s=3.0, rise_s=1.0, rate_hz=1000.0, motor_amp_m=1.2e-3,
                           pressure_ripple_pa=0.0, motor_noise_m=0.0, kind="penetration", seed=0) -> RunSignals:
    """Several insertions in one run, as C1's protocol toggles the motor master between
    modes: `trials` = [(peak_n, assist_hz), ...]. Trial k starts at 1 + k trial_s: contact
    0.5 s in, a linear rise to the peak over `rise_s`, puncture, 0.2 N of shaft friction,
    retraction to 0 after 1 s. The motor master oscillates at assist_hz (0: holds still,
    with `motor_noise_m` of encoder noise); line3 = load / A_0 plus a ripple of
    `pressure_ripple_pa` at the assist frequency (what the motor master pumps)."""
    n = int(round((1.0 + len(trials) * trial_s) * rate_hz))
    t = np.arange(n) / rate_hz
    rng = np.random.default_rng(seed)
    f = np.zeros(n)
    motor = rng.normal(0, motor_noise_m, n) if motor_noise_m else np.zeros(n)
    ripple = np.zeros(n)
    for k, (peak, hz) in enumerate(trials):
        t0 = 1.0 + k * trial_s
        tau = t - (t0 + 0.5)
        rise = (tau >= 0) & (tau < rise_s)
        f = np.where(rise, peak * tau / rise_s, f)
        f = np.where((tau >= rise_s) & (tau < rise_s + 1.0), 0.2, f)
        if hz > 0:
            seg = (t >= t0) & (t < t0 + trial_s - 0.5)
            motor = np.where(seg, motor_amp_m * np.sin(2 * np.pi * hz * (t - t0)), motor)
            ripple = np.where(seg, pressure_ripple_pa * np.sin(2 * np.pi * hz * (t - t0)), ripple)
    cols = {"needle_force": f, "line3": f / 0.675e-4 + ripple, "needle_deflection": f * 1e-3, "motor_z": motor,
            "master_z": 0.045 * t, "slave_z": 0.045 * t}
    return RunSignals.from_flat(t, cols, metadata={"kind": kind} if kind else {})


def fixture_run(*, fault_at_psi=3.0, latency_s=0.01, regulate=True, mirror=True, raise_fault=True,
                rate_hz=1000.0, kind="virtual_fixture", seed=0) -> RunSignals:
    """Human pushes line1 up (1 psi/s from t = 1 s, measured with 0.02 psi noise); when the
    measured |P| first exceeds fault_at_psi the fault bit rises, `latency_s` later the servos
    switch to the pressure loop; then |P| decays to ~0 and the motor master moves opposite
    to the human master."""
    t = np.arange(0, 12, 1 / rate_hz)
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, 0.02, t.size)
    meas = np.clip(t - 1.0, 0, None) + noise  # psi
    t_fault = t[np.argmax(meas > fault_at_psi)]
    t_switch = t_fault + latency_s
    i_sw = np.searchsorted(t, t_switch)
    human = 0.005 * np.sin(2 * np.pi * 0.5 * t)
    if regulate:
        p = np.where(t < t_switch, meas, meas[i_sw] * np.exp(-(t - t_switch) / 0.1) + noise)
    else:
        p = meas
    p = p * PSI_PA
    fault = np.where(t >= t_fault, 1, 0) if raise_fault else np.zeros_like(t)
    loop = np.where(t >= t_switch, 0b111, 0) if raise_fault else np.zeros_like(t)
    dev = human - human[i_sw]
    motor = np.where(t >= t_switch, (-1 if mirror else 1) * dev, 0.0)
    meta = {"kind": kind} if kind else {}
    return RunSignals.from_flat(t, {"line1": p, "line2": np.zeros_like(t), "ctrl_fault": fault,
                                    "ctrl_pressure_loop": loop, "master_q1": human, "motor_q1": motor},
                                metadata=meta)


def merge(*parts: RunSignals, metadata: dict | None = None) -> RunSignals:
    """One run from several (topics on different clocks)."""
    topics = {}
    for p in parts:
        topics.update(p.topics)
    return RunSignals(topics=topics, metadata=dict(metadata or {}))


class LinearFK:
    """A stand-in kinematics: theta = K (q1 - q2), phi = PHI0 + K (q1 + q2) / 2. Known,
    invertible and cheap, so angle checks can be tested apart from the real geometry."""

    K = 5.0  # rad/m
    PHI0 = 0.3

    @classmethod
    def theta_phi(cls, q1, q2):
        return cls.K * (q1 - q2), cls.PHI0 + cls.K * (q1 + q2) / 2

    @classmethod
    def q(cls, theta, phi):
        s = 2 * (phi - cls.PHI0) / cls.K
        d = theta / cls.K
        return (s + d) / 2, (s - d) / 2


def angle_comp_run(*, ol_deg=(3.81, 2.19), cl_deg=(2.95, 1.17), t_on_s=57.0, dur_s=120.0, signal=True,
                   kind="angle_compensation") -> RunSignals:
    """Human master moves q1, q2 (1 kHz); IMU (100 Hz) = FK(master) + a sinusoidal error of
    the given rms (deg) before and after the feedback switch at t_on_s."""
    t1 = np.arange(0, dur_s, 1e-3)
    q1 = 0.004 * np.sin(2 * np.pi * 0.1 * t1)
    q2 = 0.003 * np.sin(2 * np.pi * 0.07 * t1 + 1.0)
    fb = (t1 >= t_on_s).astype(float)
    t2 = np.arange(0, dur_s, 1e-2)
    th, ph = LinearFK.theta_phi(np.interp(t2, t1, q1), np.interp(t2, t1, q2))
    shape = np.sin(2 * np.pi * 0.37 * t2) * np.sqrt(2)  # rms 1 over whole periods
    d = np.pi / 180
    e_th = np.where(t2 < t_on_s, ol_deg[0], cl_deg[0]) * d * shape
    e_ph = np.where(t2 < t_on_s, ol_deg[1], cl_deg[1]) * d * shape
    cols1 = {"master_q1": q1, "master_q2": q2}
    if signal:
        cols1["ctrl_angle_feedback"] = fb
    a = RunSignals.from_flat(t1, cols1)
    b = RunSignals.from_flat(t2, {"imu_theta": th + e_th, "imu_phi": ph + e_ph})
    return merge(a, b, metadata={"kind": kind} if kind else {})


def kinematic_run(*, offset_deg=0.0, noise_deg=0.2, imu_delay_s=0.0, stroke_m=0.004, dur_s=30.0, seed=0) -> RunSignals:
    """Slave q1, q2 at 1 kHz; IMU at 100 Hz = FK(slave at t - imu_delay_s) + offset + noise."""
    t1 = np.arange(0, dur_s, 1e-3)
    q1 = stroke_m * np.sin(2 * np.pi * 0.2 * t1)
    q2 = 0.8 * stroke_m * np.sin(2 * np.pi * 0.13 * t1 + 0.5)
    t2 = np.arange(0, dur_s, 1e-2)
    td = t2 - imu_delay_s
    th, ph = LinearFK.theta_phi(np.interp(td, t1, q1), np.interp(td, t1, q2))
    rng = np.random.default_rng(seed)
    d = np.pi / 180
    th = th + offset_deg * d + rng.normal(0, noise_deg * d, t2.size)
    ph = ph + rng.normal(0, noise_deg * d, t2.size)
    a = RunSignals.from_flat(t1, {"slave_q1": q1, "slave_q2": q2})
    b = RunSignals.from_flat(t2, {"imu_theta": th, "imu_phi": ph})
    return merge(a, b, metadata={"kind": "free"})


def verdicts_of(result, group: str) -> dict:
    """{verdict name: Verdict} of one check group in a ValidationResult."""
    return {v.check_id.split(".", 1)[1]: v for v in result.verdicts if v.check_id.split(".", 1)[0] == group}
