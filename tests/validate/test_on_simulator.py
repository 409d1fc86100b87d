"""The validator on simulator output (mrlab.sim, calibrated to the paper): the protocol's
own checks pass, the kind is recognised without metadata, integrity and kinematics hold.
Figures the simulator does not reproduce are reported by the verdicts, not hidden here."""

import pytest

from mrlab.validate import detect_kind, validate_run

sim = pytest.importorskip("mrlab.sim")

OWN_GROUP = {
    "staircase": "motion_transmission",
    "trapezoid": "dynamic_tracking",
    "chirp": "frequency_response",
    "insertion_steps": "insertion_motion",
    "insertion_force": "insertion_force",
    "virtual_fixture": "virtual_fixture",
    "angle_compensation": "angle_compensation",
}
TUBING_M = {"staircase": 12.19, "trapezoid": 12.19, "chirp": 12.19}  # A-figures: 40 ft line


@pytest.fixture(scope="module")
def simulated():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = sim.simulate(name, tubing_length_m=TUBING_M.get(name, 4.572))
        return cache[name]

    return get


@pytest.mark.parametrize("name", list(OWN_GROUP))
def test_protocol_checks_pass_on_simulator(spec, simulated, name):
    run = simulated(name)
    res = validate_run(run, spec)
    assert res.kind == name and not res.kind_detected
    own = [v for v in res.verdicts if v.check_id.startswith(OWN_GROUP[name] + ".")]
    assert own, "the protocol's own check group ran"
    bad = [(v.check_id, v.value, v.reason) for v in own if v.status != "pass"]
    assert not bad
    others = [v for v in res.verdicts if v.check_id.split(".")[0] in ("integrity", "limits")]
    assert all(v.status == "pass" for v in others), [(v.check_id, v.reason) for v in others if v.status != "pass"]
    kin = [v for v in res.verdicts if v.check_id in ("kinematics.theta_residual", "kinematics.phi_residual")]
    assert len(kin) == 2 and all(v.status == "pass" for v in kin)  # IMU = FK(slave) + bias + noise


@pytest.mark.parametrize("name", list(OWN_GROUP))
def test_kind_recognised_on_simulator(simulated, name):
    run = simulated(name)
    meta = dict(run.metadata)
    meta.pop("kind", None)
    run2 = type(run)(topics=run.topics, t0_ns=run.t0_ns, events=run.events, metadata=meta)
    found, why = detect_kind(run2)
    assert found == name, why


def test_penetration_against_simulated_baseline(spec, simulated):
    res = validate_run(simulated("penetration"), spec, baseline=simulated("penetration_baseline"))
    g = {v.check_id.split(".", 1)[1]: v for v in res.verdicts if v.check_id.startswith("penetration.")}
    assert set(g) == {"peak_force_reduction", "mean_force_reduction", "mean_pressure_reduction", "deflection_reduction"}
    for n in ("peak_force_reduction", "mean_force_reduction", "deflection_reduction"):
        assert g[n].status == "pass", (n, g[n].value)
    # every reduction is measured (a number between 0 and 1), whatever its verdict
    assert all(v.status != "inconclusive" and 0 < v.value < 1 for v in g.values())
    alone = validate_run(simulated("penetration_baseline"), spec)
    assert all(v.status == "inconclusive" for v in alone.verdicts if v.check_id.startswith("penetration."))
