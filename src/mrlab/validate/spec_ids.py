"""The SPECS.md IDs a spec file may cite. Kept here, not read from ../shared at run time;
`tests/validate/test_spec_ids.py` checks this list against SPECS.md's tables."""

from __future__ import annotations

KNOWN_SPEC_IDS: frozenset[str] = frozenset(
    [f"G{i}" for i in range(1, 11)]
    + [f"A{i}" for i in range(1, 7)]
    + [f"N{i}" for i in range(1, 6)]
    + [f"C{i}" for i in range(1, 5)]
    + [f"M{i}" for i in range(1, 5)]
    + [f"K{i}" for i in range(1, 5)]
)
