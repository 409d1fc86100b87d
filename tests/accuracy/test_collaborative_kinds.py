"""The accuracy modules of the collaborative and clock kinds (fixture C2, compensation
C3/C4, penetration C1, integrity): the issue's cases sit in the bounded grid, each kind
has inputs that must not pass, and the grid's truth matches the issue's targets
(fixture latency 5 ms, rms angle errors 5 %)."""

from __future__ import annotations

from mrlab.accuracy import all_cases

MODULES = ("fixture", "compensation", "penetration", "integrity")


def _by_module():
    out: dict[str, list] = {m: [] for m in MODULES}
    for c in all_cases():
        m = c.module.rsplit(".", 1)[-1]
        if m in out:
            out[m].append(c)
    return out


def test_issue_cases_are_in_the_bounded_grid():
    quick = {c.name for c in all_cases(quick_only=True)}
    assert {"fixture-issue-0.4psi-s-0.03psi", "clock-200ms-hole-perfect-1khz", "comp-c4-table",
            "fixture-no-fault-raised"} <= quick


def test_every_kind_has_must_not_pass_inputs_and_a_full_grid():
    for m, cs in _by_module().items():
        assert any(c.must_not_pass for c in cs if c.quick), m
        assert len([c for c in cs if not c.quick]) >= 8, m  # the -m slow grid


def test_targets_are_the_issues():
    for c in _by_module()["fixture"]:
        for cid, e in c.truth.items():
            if cid.endswith("_latency"):
                assert e.abs_tol == 0.005
    for c in _by_module()["compensation"]:
        for cid, e in c.truth.items():
            if cid.endswith("_rms_closed"):
                assert e.rel_tol == 0.05
