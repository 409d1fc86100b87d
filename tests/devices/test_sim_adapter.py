"""The simulator adapter's fast per-cycle path against the simulator's own `Robot.step`
(one sensor model)."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.devices.port import DeviceCommand, State
from mrlab.devices.sim_adapter import SimAdapter
from mrlab.sim.robot import Command, Robot

QUIET = {"sensors_pressure_noise_pa": 0.0, "sensors_slave_position_noise_m": 0.0, "sensors_force_noise_n": 0.0,
         "sensors_imu_noise_rad": 0.0, "sensors_imu_bias_rad": 0.0}  # fmt: skip


def test_adapter_equals_robot_step_with_noise_off():
    """read() at cycle k advances the physics under the command written at k - 1, as
    Robot.step does with that command: both read the simulator's one sensor model, so
    every signal, the IMU included, is equal to 1e-12."""
    from mrlab.sim import load_parameters

    robot = Robot(load_parameters(**QUIET), tubing_length_m=6.1)
    ad = SimAdapter(params=QUIET, tubing_length_m=6.1)
    ad.configure()
    ad.activate(0.0)
    assert ad.state is State.ACTIVE and ad.capabilities.simulated
    dc = DeviceCommand()
    last = Command()
    moved = 0.0
    for k in range(400):
        t = k * 1e-3
        s = ad.read(t, 1e-3)
        ref = robot.step(1e-3, last).as_dict()
        for name, v in s.items():
            assert v == pytest.approx(ref[name], abs=1e-12), (k, name)
        moved = max(moved, abs(s["slave_q1"]))
        human = 0.004 * np.sin(2 * np.pi * 2 * t)
        motor = 0.002 if k > 100 else 0.0
        dc.human_q1_m, dc.q2_m = human, motor
        ad.write(t, 1e-3, dc)
        last = Command(human=(human, 0.0, 0.0), motor_m=(0.0, motor, 0.0))
    assert moved > 1e-3  # the comparison covered real motion


def test_adapter_estop_freezes_the_motor():
    ad = SimAdapter()
    ad.configure()
    ad.activate(0.0)
    dc = DeviceCommand(q1_m=0.01)
    for k in range(200):
        ad.read(k * 1e-3, 1e-3)
        ad.write(k * 1e-3, 1e-3, dc)
    dc.estop = True
    ad.write(0.2, 1e-3, dc)
    m0 = ad.read(0.201, 1e-3)["motor_q1"]
    dc2 = DeviceCommand(q1_m=-0.01)  # commands after the e-stop are ignored
    for k in range(300):
        s = ad.read(0.202 + k * 1e-3, 1e-3)
        ad.write(0.202 + k * 1e-3, 1e-3, dc2)
    assert 0.0 < m0 < 0.01
    assert s["motor_q1"] == pytest.approx(m0, abs=2e-5)  # held (servo settles within 20 um)
    ad.shutdown()
    assert ad.state is State.FINALIZED
