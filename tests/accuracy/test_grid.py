"""The accuracy grid through ingest and the validation engine: every case within its
tolerance (A6 bandwidth 5 %, delay 10 ms; dead zone 0.2 mm; gains and r 0.01; ...), with
its required statuses, and no nonsense input passing. The bounded grid runs by default,
the full grid with `-m slow` (see docs/accuracy.md, `mrlab accuracy`)."""

from __future__ import annotations

import pytest

from mrlab.accuracy import all_cases, evaluate
from mrlab.validate import load_spec

QUICK = all_cases(quick_only=True)
FULL = [c for c in all_cases() if not c.quick]


@pytest.fixture(scope="module")
def spec():
    return load_spec()


@pytest.mark.parametrize("case", QUICK, ids=[c.name for c in QUICK])
def test_bounded_grid(case, spec):
    out = evaluate(case, spec)
    assert not out.problems(), "\n".join(out.problems())


@pytest.mark.slow
@pytest.mark.parametrize("case", FULL, ids=[c.name for c in FULL])
def test_full_grid(case, spec):
    out = evaluate(case, spec)
    assert not out.problems(), "\n".join(out.problems())


def test_the_issue_cases_are_in_the_bounded_grid():
    names = {c.name for c in QUICK}
    assert {"chirp-at-spec-40ft", "chirp-issue-1.1hz-0.10s", "staircase-as-chirp", "steps-as-chirp",
            "noise-as-chirp", "flat-as-chirp"} <= names
