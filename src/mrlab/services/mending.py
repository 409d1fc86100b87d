"""Mending a run's metadata: what a re-upload of the same bytes ignored, and edits (kind,
line length, feedback time, tags, baseline...) applied with an audit trail, followed by a
re-validation when a changed field bears on verdicts."""

from __future__ import annotations

import json
import logging
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from mrlab.errors import MrlabError
from mrlab.runmeta import BY_KEY, EDITABLE, MetaFieldError, from_text
from mrlab.services.validator import Validation, Validator
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import edit_run, get_run, has_run, run_metadata
from mrlab.store.catalog.tables import RunAudit
from mrlab.store.catalog.validations import history

log = logging.getLogger(__name__)
TAG_OPS = ("add_tags", "remove_tags")


def _shown(key: str, value: Any) -> str:
    f = BY_KEY[key]
    text = f.to_text(value)
    return f"{text!r}{' ' + f.unit if f.unit and text is not None else ''}" if text is not None else "nothing"


def how_to_change(run_id: str, key: str, value: Any) -> str:
    """The PATCH request and the CLI command that set `key` of `run_id` to `value`."""
    f = BY_KEY[key]
    body = json.dumps({key: value})
    text = f.to_text(value) or ""
    return f"PATCH /api/v1/runs/{run_id} {body} or `mrlab runs edit {run_id} --{f.cli[0]} {shlex.quote(text)}`"


def reupload_warnings(run_id: str, sent: Mapping[str, Any], stored_meta: Mapping[str, str]) -> list[str]:
    """One warning per field sent with a re-upload that differs from the existing run:
    the bytes are the same, so the run is returned unchanged and the field ignored."""
    stored = from_text(stored_meta)
    out = []
    for key, value in sent.items():
        f = BY_KEY[key]
        if f.same(value, stored.get(key)):
            continue
        head = (f"field {key!r} ignored: sent {_shown(key, value)}, run {run_id} has {_shown(key, stored.get(key))} "
                f"(the same file was uploaded before, so the existing run is returned)")
        if f.editable:
            out.append(f"{head}; to change it: {how_to_change(run_id, key, value)}")
        else:
            out.append(f"{head}; it cannot be changed after upload: {f.description}")
    return out


def parse_edit(body: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """(values, tag_ops) of an edit: canonical values of editable fields (None clears;
    aliases converted) and the tags to add and remove. MetaFieldError names the field."""
    known = {f.key: f for f in EDITABLE}
    values: dict[str, Any] = {}
    given_by: dict[str, str] = {}
    ops: dict[str, list[str]] = {}
    for name, raw in body.items():
        if name in TAG_OPS:
            ops[name] = BY_KEY["tags"].parse(raw, name) if raw is not None else []
            continue
        f = known.get(name)
        if f is None:
            why = ("fixed at upload" if name in BY_KEY else "unknown field")
            raise MetaFieldError(name, f"{why}; editable: {', '.join(sorted([*known, *TAG_OPS]))}")
        key, value = f.canonical(raw, name)
        if value is None and BY_KEY[key].required:
            raise MetaFieldError(name, "may not be cleared")
        if key in values and not BY_KEY[key].same(values[key], value):
            raise MetaFieldError(name, f"disagrees with {given_by[key]}")
        values[key], given_by[key] = value, name
    return values, ops


@dataclass
class MendResult:
    """What an edit changed, the validations it caused (newest last) and any warnings."""

    run_id: str
    changes: list[RunAudit]
    validations: list[Validation] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def mend_run(catalog: Catalog, validator: Validator, run_id: str, body: Mapping[str, Any], *, who: str,
             token_id: str | None = None, spec_version: str | None = None, auto_validate: bool = True) -> MendResult:
    """Apply an edit (one transaction, audited), then re-validate when a changed field bears
    on verdicts: under every spec version the run was validated under, and under
    `spec_version` (latest if None) when `auto_validate` or the run was validated before."""
    values, ops = parse_edit(body)
    with catalog.session() as s:
        run = get_run(s, run_id)
        baseline = values.get("baseline_run")
        if baseline is not None and (baseline == run_id or not has_run(s, baseline)):
            raise MetaFieldError("baseline_run", f"no other run {baseline!r} to compare {run_id} with")
        if ops:
            tags = list(values["tags"] if "tags" in values else from_text(run_metadata(run)).get("tags", []))
            tags += [t for t in ops.get("add_tags", []) if t not in tags]
            values["tags"] = [t for t in tags if t not in set(ops.get("remove_tags", []))]
        changes = edit_run(s, run_id, values, who=who, token_id=token_id)
        versions = [v.spec_version for v in history(s, run_id)]
    result = MendResult(run_id, changes)
    if not any(BY_KEY[c.field].affects_verdicts for c in changes):
        return result
    again = list(dict.fromkeys(reversed(versions)))  # each version once, oldest first
    if auto_validate or versions:
        latest = validator.spec(spec_version)[0].version
        again = [v for v in again if v != latest] + [latest]  # the configured spec last: the run's verdict
    for version in again:
        try:
            result.validations.append(validator.validate(run_id, spec_version=version))
        except (MrlabError, OSError, ValueError) as exc:
            log.warning("re-validation of %s under %s after an edit failed: %s", run_id, version, exc)
            result.warnings.append(f"re-validation under spec {version} failed: {exc}")
    return result
