"""Accuracy suite: logs of known truth, written from physics of our own, through the real
ingest edge and validation engine; each estimator's bias, spread and validity limits.

    mrlab accuracy --out docs/accuracy.md          # full grid (python -m mrlab.accuracy)
    mrlab accuracy --quick                          # the bounded grid the tests run

How to add a kind (one module per kind, found by discovery in `registry`):

1. Create `src/mrlab/accuracy/<kind>.py` (a name without a leading underscore) defining
   `cases() -> list[Case]` and `generate(case: Case) -> Sample`.
2. Each `Case` names the kind it is uploaded as, a unique `name`, a grid `region` label,
   the generator `params`, the `truth` per check id (`Expect(value, abs_tol=..., rel_tol=...)`
   in the verdict's SI unit), any required `status` per check id, the check ids that
   `must_not_pass` (nonsense inputs), and `quick=True` for the bounded default grid.
3. `generate` simulates the log from the case's params with the models in `physics` (or
   its own, never the checks' analysis code nor `mrlab.sim`) and returns
   `Sample(rigcsv.write_csv(...), "<name>.csv", {"kind": ..., "tubing_length_m": ...})`.
4. `tests/accuracy/test_grid.py` then runs the new quick cases and asserts them; the full
   grid runs with `-m slow`; `mrlab accuracy` writes them into docs/accuracy.md.
"""

from typing import TYPE_CHECKING

from mrlab.lazy import exports

# lazy (mrlab.lazy): registering the `mrlab accuracy` command must not load validation
_EXPORTS = {"Case": "case", "Expect": "case", "Sample": "case", "all_cases": "registry", "generate": "registry",
            "kind_modules": "registry", "Outcome": "runner", "aggregate": "runner", "evaluate": "runner"}
__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from mrlab.accuracy.case import Case, Expect, Sample
    from mrlab.accuracy.registry import all_cases, generate, kind_modules
    from mrlab.accuracy.runner import Outcome, aggregate, evaluate

__all__ = ["Case", "Expect", "Outcome", "Sample", "aggregate", "all_cases", "evaluate", "generate", "kind_modules"]
