"""MR image quality (M1-M3): protocol conformance of a scan, and the SNR change and
geometric distortion of a robot configuration against its no-robot baseline. The image
analysis (`mrlab.scan`: a `ScanAnalysis`, or the `scan.evidence.ScanEvidence` read back
from the run file) comes in as `run.attachments['scan_analysis']` (and the baseline's;
`'scan_analysis_missing'` says why there is none); thresholds come from the spec group
like every other check."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mrlab.validate.checks.base import CheckDef, Context
from mrlab.validate.verdict import Verdict

if TYPE_CHECKING:  # mrlab.scan loads scipy: imported when a scan run is checked
    from mrlab.scan.checks import CheckedScan

CONFIGS = ("bedside", "in_bore", "actuating")
AXES = ("sagittal", "axial")


def _rule_max(ctx: Context, name: str) -> float | None:
    rule = ctx.group.rules.get(name)
    return None if rule is None else rule.hi + rule.tolerance


def _checked_scan(value: object, whose: str) -> CheckedScan:
    """The attached `scan_analysis`, as the scan checks read it (TypeError for anything else)."""
    from mrlab.scan.checks import CheckedScan  # deferred: start-up time (issue 19), loads scipy only when used

    if not isinstance(value, CheckedScan):
        raise TypeError(f"{whose} scan_analysis attachment is a {type(value).__name__}, not a ScanAnalysis or ScanEvidence")
    return value


def check_mr_image_quality(ctx: Context) -> None:
    # mrlab.scan loads scipy.ndimage: only DICOM scan runs pay for it (not every validation)
    from mrlab.scan import (  # deferred: start-up time (issue 19), loads scipy only when used
        AcquisitionSpec,
        ImageQualityThresholds,
        acquisition_checks,
        scan_checks,
    )
    from mrlab.scan.checks import (  # deferred: start-up time (issue 19), loads scipy only when used
        not_applicable,
        protocol_mismatch,
    )

    attached = ctx.run.attachments.get("scan_analysis")
    if attached is None:
        why = ctx.run.attachments.get("scan_analysis_missing")
        ctx.inconclusive_all(str(why) if why else "no scan analysis attached: not a DICOM scan run")
        return
    analysis = _checked_scan(attached, "the run's")
    p = ctx.param
    m1 = AcquisitionSpec(spec_id="M1", spin_echo=bool(p("m1_spin_echo")), tr_s=p("m1_tr_s"), te_s=p("m1_te_s"),
                      flip_rad=p("m1_flip_rad"), fov_m=tuple(p("m1_fov_m")), pixel_spacing_m=tuple(p("m1_pixel_spacing_m")),
                      tr_tol_s=p("m1_tr_tol_s"), te_tol_s=p("m1_te_tol_s"), flip_tol_rad=p("m1_flip_tol_rad"),
                      fov_tol_m=p("m1_fov_tol_m"), pixel_tol_m=p("m1_pixel_tol_m"), spec_version=ctx.spec.version)
    found = acquisition_checks(analysis, m1)
    cfg = analysis.configuration
    if cfg != "baseline":
        base = ctx.baseline.attachments.get("scan_analysis") if ctx.baseline is not None else None
        if base is None:
            ctx.inconclusive_all(f"a {cfg!r} scan is judged against its baseline scan: none given (baseline_run)",
                                 names=[n for n in ctx.group.rules if n.endswith(cfg)])
        else:
            snr = {c: v for c in CONFIGS if (v := _rule_max(ctx, f"snr_change_{c}")) is not None}
            dist = {c: {a: v for a in AXES if (v := _rule_max(ctx, f"distortion_{a}_{c}")) is not None} for c in CONFIGS}
            t = ImageQualityThresholds(
                snr_change_pct_max=snr, distortion_pct_max={c: d for c, d in dist.items() if d},
                m3_axes={"sagittal": p("m3_sagittal_axis"), "axial": p("m3_axial_axis")},
                snr_method=p("snr_method"), coverage_k=p("coverage_k"),
                require_resolvable=bool(p("require_resolvable")), spec_version=ctx.spec.version)
            compared = scan_checks(_checked_scan(base, "the baseline's"), analysis, t)
            why = protocol_mismatch(found)
            found += not_applicable(compared, why) if why else compared
    for d in found:
        d = dict(d)
        if d["status"] != "pass" and not d.get("reason"):
            d["reason"] = "not decided"
        d["margin"] = d.get("margin", math.nan)
        ctx.out.append(Verdict(**d))


CHECK = CheckDef(
    check_mr_image_quality,
    frozenset(f"snr_change_{c}" for c in CONFIGS) | frozenset(f"distortion_{a}_{c}" for a in AXES for c in CONFIGS),
    needs=("scan_analysis attachment",),
    params=("snr_method", "coverage_k", "require_resolvable", "m3_sagittal_axis", "m3_axial_axis",
            "m1_spin_echo", "m1_tr_s", "m1_te_s", "m1_flip_rad", "m1_fov_m", "m1_pixel_spacing_m",
            "m1_tr_tol_s", "m1_te_tol_s", "m1_flip_tol_rad", "m1_fov_tol_m", "m1_pixel_tol_m"),
)
