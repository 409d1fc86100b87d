"""Spec validation: versioned spec files, pure checks over run columns, traceable verdicts.

    spec = load_spec()                      # latest specs/v<N>.toml
    result = validate_run(run, spec)        # kind from metadata, else recognised
    for v in result.verdicts: v.to_dict()   # mrlab.Verdict fields + details
"""

from typing import TYPE_CHECKING

from mrlab.lazy import exports

# lazy (mrlab.lazy): `from mrlab.validate import load_spec` does not load the checks and
# their analysis stack (scipy); `validate_run` and `CHECKS` do, on first use
_EXPORTS = {
    "SpecError": "spec", "CHECKS": "checks", "detect_kind": "detect", "resolve_kind": "engine",
    "validate_run": "engine", "Group": "spec", "Rule": "spec", "Spec": "spec", "load_spec": "spec",
    "parse_spec": "spec", "spec_versions": "spec_files", "specs_dir": "spec_files", "KNOWN_SPEC_IDS": "spec_ids",
    "ValidationResult": "verdict", "Verdict": "verdict",
}
__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from mrlab.errors import SpecError
    from mrlab.validate.checks import CHECKS
    from mrlab.validate.detect import detect_kind
    from mrlab.validate.engine import resolve_kind, validate_run
    from mrlab.validate.spec import Group, Rule, Spec, load_spec, parse_spec
    from mrlab.validate.spec_files import spec_versions, specs_dir
    from mrlab.validate.spec_ids import KNOWN_SPEC_IDS
    from mrlab.validate.verdict import ValidationResult, Verdict

__all__ = [
    "CHECKS", "Group", "KNOWN_SPEC_IDS", "Rule", "Spec", "SpecError", "ValidationResult", "Verdict",
    "detect_kind", "load_spec", "parse_spec", "resolve_kind", "spec_versions", "specs_dir", "validate_run",
]
