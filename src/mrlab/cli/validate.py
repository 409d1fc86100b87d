"""`mrlab validate RUN [--spec VERSION] [--force]`: verdicts of one run; exit 5 (spec
failed) on a 'fail'."""

from __future__ import annotations

import click

from mrlab.cli import exits
from mrlab.cli.common import emit, json_option


@click.command("validate")
@click.argument("run_id")
@click.option("--spec", help="Spec version, e.g. v1 (default: latest).")
@click.option("--force", is_flag=True, help="Recompute even if cached.")
@json_option
def validate(run_id: str, spec: str | None, force: bool, as_json: bool) -> int:
    """Validate RUN_ID against a spec version; exit 5 when its verdict is 'fail'."""
    from mrlab.services.quick import cached_validation  # deferred: start-up of mrlab validate (issue 19)

    out = None if force else cached_validation(run_id, spec)  # a SQLite catalog: no SQLAlchemy, no checks
    if out is None:
        from mrlab.services import Services  # deferred: start-up of mrlab validate (issue 19)
        from mrlab.settings import get_settings  # deferred: start-up of mrlab validate (issue 19)

        svc = Services(get_settings(auto_validate=False))
        try:
            out = svc.validator.validate(run_id, spec_version=spec, force=force).to_json()
        finally:
            svc.shutdown()

    def text():
        how = "recognised" if out["kind_detected"] else "given"
        yield (f"{run_id}: {out['status'].upper()} under spec {out['spec_version']} "
               f"(kind {out['kind']}, {how}){' [cached]' if out['cached'] else ''}"
               + (f": {out['status_reason']}" if out.get("status_reason") else ""))
        for v in out["verdicts"]:
            val = "-" if v["value"] is None else f"{v['value']:.4g}"
            thr = "-" if v["threshold"] is None else f"{v['threshold']:.4g}"
            yield (f"  {v['status']:14} {v['check_id']:44} {val:>10} vs {thr:>10} {v['unit'] or '':4} "
                   f"[{','.join(v['spec_ids'])}] {v['reason'] or ''}")

    emit(out, as_json, text)
    return exits.SPEC_FAILED if out["status"] == "fail" else exits.OK
