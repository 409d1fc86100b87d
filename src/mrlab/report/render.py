"""A Report as self-contained HTML (inline CSS and SVG, no scripts), JSON, and JUnit XML
(one suite per rig, one case per run and check; regressions as their own suite)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from datetime import UTC, datetime
from html import escape

from mrlab.report.content import Report
from mrlab.report.metrics import key_metric
from mrlab.report.svg import trend_svg

FORMATS = {"html": ".html", "json": ".json", "junit": ".xml"}
MEDIA_TYPES = {"html": "text/html; charset=utf-8", "json": "application/json", "junit": "application/xml"}

CSS = """
body{font:14px/1.4 system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px;color:#212121;background:#fff}
h1{font-size:22px;margin:0 0 4px}h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #ddd}
.meta{color:#616161;margin-bottom:16px}
.cards{display:flex;gap:12px;flex-wrap:wrap}.card{border:1px solid #ddd;border-radius:6px;padding:10px 16px;min-width:120px}
.card b{display:block;font-size:26px}.card.pass b{color:#2e7d32}.card.fail b{color:#c62828}
.card.inconclusive b{color:#757575}.card.regr b{color:#c62828}.card.error b{color:#ef6c00}
.banner{padding:10px 14px;border-radius:6px;margin:14px 0;font-weight:600}
.banner.bad{background:#ffebee;color:#b71c1c}.banner.good{background:#e8f5e9;color:#1b5e20}
table{border-collapse:collapse;margin:6px 0}td,th{border:1px solid #e0e0e0;padding:3px 6px;text-align:left}
th{background:#f5f5f5}td.pass{background:#c8e6c9}td.fail{background:#ffcdd2}td.inconclusive{background:#eeeeee}td.not_applicable{background:#fff;color:#9e9e9e}
td.error{background:#ffe0b2}.matrix td{text-align:center;font-size:11px}.matrix th.v{writing-mode:vertical-rl;
transform:rotate(180deg);font-weight:400;font-size:11px;white-space:nowrap}
.plots{display:flex;flex-wrap:wrap;gap:10px}.tag{font-size:11px;padding:1px 5px;border-radius:3px;background:#eee}
.tag.new{background:#c62828;color:#fff}a{color:#1565c0}
"""


def _when(t_ns: int | None) -> str:
    if t_ns is None:
        return "-"
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M")


def _num(v: float | None, unit: str, check_id: str = "") -> str:
    """A value in the key metric's display unit (mm, ms, ...) when it is one, else SI."""
    if v is None or not math.isfinite(v):
        return "-"
    m = key_metric(check_id) if check_id else None
    if m:
        return f"{v * m.scale:.4g} {escape(m.display_unit) if m.display_unit != '1' else ''}".strip()
    return f"{v:.4g} {escape(unit) if unit != '1' else ''}".strip()


def to_json(report: Report) -> str:
    """The report as JSON; non-finite numbers become null."""
    return json.dumps(_finite(report.to_dict()), indent=1, allow_nan=False)


def _finite(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def to_html(report: Report) -> str:
    rc, vc = report.run_counts, report.verdict_counts
    link = lambda rid: f'<a href="{escape(report.viewer_url(rid))}">{escape(rid)}</a>'  # noqa: E731
    h = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
         f"<title>mrlab nightly report {escape(report.date)}</title><style>{CSS}</style></head><body>",
         f"<h1>Nightly validation report {escape(report.date)}</h1>",
         f"<div class='meta'>spec {escape(report.spec_version)} · generated {escape(report.created_at)} · "
         f"runs since {escape(report.since or 'the beginning')} · previous report "
         f"{escape(report.previous_date or 'none')} · {report.n_validated} validated now, "
         f"{len(report.runs) - report.n_validated} from the cache</div>"]
    n_new = sum(g.new for g in report.regressions)
    if report.regression:
        h.append(f"<div class='banner bad' id='verdict'>REGRESSION: {len(report.regressions)} regression(s), "
                 f"{n_new} new since the previous report</div>")
    else:
        h.append("<div class='banner good' id='verdict'>No regression</div>")
    h.append("<h2>Summary</h2><div class='cards'>")
    for cls, label, n in (("pass", "runs passing", rc["pass"]), ("fail", "runs failing", rc["fail"]),
                          ("inconclusive", "runs inconclusive", rc["inconclusive"]), ("error", "runs in error", rc["error"]),
                          ("regr", "regressions", len(report.regressions))):
        h.append(f"<div class='card {cls}'><b>{n}</b>{label}</div>")
    h.append("</div>")
    h.append(f"<p>Verdicts: {vc['pass']} pass, {vc['fail']} fail, {vc['inconclusive']} inconclusive, "
             f"{vc.get('not_applicable', 0)} not applicable (signals the run does not have; never a failure).</p>")
    if report.newly_failing:
        h.append("<p><b>Newly failing</b> (not failing in the previous report): "
                 + ", ".join(f"{escape(r)} / {escape(c)}" for r, c in report.newly_failing) + "</p>")
    else:
        h.append("<p><b>Newly failing</b>: nothing.</p>")
    if report.no_longer_failing:
        h.append("<p>No longer failing: " + ", ".join(f"{escape(r)} / {escape(c)}" for r, c in report.no_longer_failing) + "</p>")

    h.append("<h2>Regressions</h2><p class='meta'>Passed before on the same rig, fails now (out_of_spec); "
             "or a passing value that drifted from its trailing median (drift).</p>")
    if report.regressions:
        h.append("<table><tr><th></th><th>rig</th><th>run</th><th>started</th><th>check</th><th>kind</th>"
                 "<th>value</th><th>limit / median</th><th>why</th></tr>")
        for g in report.regressions:
            tag = "<span class='tag new'>new</span>" if g.new else "<span class='tag'>known</span>"
            h.append(f"<tr><td>{tag}</td><td>{escape(g.rig)}</td><td>{link(g.run_id)}</td><td>{_when(g.start_ns)}</td>"
                     f"<td>{escape(g.check_id)}</td><td>{escape(g.kind)}</td><td>{_num(g.value, g.unit, g.check_id)}</td>"
                     f"<td>{_num(g.reference, g.unit, g.check_id)}</td><td>{escape(g.reason)}</td></tr>")
        h.append("</table>")
    else:
        h.append("<p>None.</p>")
    h.append("<h2>Failing without an earlier pass</h2><p class='meta'>Out of spec, but the check never "
             "passed on that rig before (a first run, a new rig, a tightened spec): not a regression.</p>")
    if report.failing_without_history:
        h.append("<table><tr><th></th><th>rig</th><th>run</th><th>started</th><th>check</th>"
                 "<th>value</th><th>limit</th><th>why</th></tr>")
        for g in report.failing_without_history:
            tag = "<span class='tag new'>new</span>" if g.new else "<span class='tag'>known</span>"
            h.append(f"<tr><td>{tag}</td><td>{escape(g.rig)}</td><td>{link(g.run_id)}</td><td>{_when(g.start_ns)}</td>"
                     f"<td>{escape(g.check_id)}</td><td>{_num(g.value, g.unit, g.check_id)}</td>"
                     f"<td>{_num(g.reference, g.unit, g.check_id)}</td><td>{escape(g.reason)}</td></tr>")
        h.append("</table>")
    else:
        h.append("<p>None.</p>")
    if report.errors:
        h.append("<h2>Runs that could not be validated</h2><table><tr><th>run</th><th>rig</th><th>error</th></tr>")
        for r in report.errors:
            h.append(f"<tr><td>{link(r.run_id)}</td><td>{escape(r.rig)}</td><td>{escape(r.error or '')}</td></tr>")
        h.append("</table>")

    h.append("<h2>Trends per rig</h2>")
    rigs = sorted({t.rig for t in report.trends})
    if not rigs:
        h.append("<p>No key metric (dead zone, bandwidth, delay, force transparency, SNR change) measured in the "
                 "look-back window.</p>")
    for rig in rigs:
        h.append(f"<h3>{escape(rig)}</h3><div class='plots'>")
        h.extend(trend_svg(t, viewer=report.viewer_url) for t in report.trends if t.rig == rig)
        h.append("</div>")

    h.append("<h2 id='scans'>MR scans per scanner and coil</h2><p class='meta'>From each scan's results: "
             "the SNR the M checks use, phantom lengths, and for ACR series the geometric accuracy lengths "
             "(190 +- 2 mm), uniformity (PIU, >= 87.5 % below 3 T, >= 82 % at 3 T) and ghosting (PSG, <= 2.5 %); "
             "shaded: the acceptance band, red: outside it. SNR has no universal band: read it against its "
             "history.</p>")
    groups = sorted({t.rig for t in report.scan_trends})
    if not groups:
        h.append("<p>No MR scan in the look-back window.</p>")
    for scanner in groups:
        h.append(f"<h3>{escape(scanner)}</h3><div class='plots'>")
        h.extend(trend_svg(t, viewer=report.viewer_url) for t in report.scan_trends if t.rig == scanner)
        h.append("</div>")

    h.append("<h2 id='twin'>Digital twin parameters per rig</h2><p class='meta'>Each rig's physical parameters "
             "fitted from its runs (`mrlab fit`); red: a point that left the rig's history (drift, e.g. trapped air "
             "rising: air in a line), flagged before any spec fails.</p>")
    drift = [(t, p) for t in report.twin_trends for p in t.points if p.flagged]
    if drift:
        h.append("<ul>" + "".join(f"<li>{escape(t.rig)}: {escape(t.check_id)} = {p.value:.4g} {escape(t.unit)} "
                                  f"(median before {p.median:.4g}) in run {escape(p.run_id)}</li>" for t, p in drift)
                 + "</ul>")
    rigs_t = sorted({t.rig for t in report.twin_trends})
    if not rigs_t:
        h.append("<p>No twin fit in the look-back window.</p>")
    for rig in rigs_t:
        h.append(f"<h3>{escape(rig)}</h3><div class='plots'>")
        h.extend(trend_svg(t, viewer=report.viewer_url) for t in report.twin_trends if t.rig == rig)
        h.append("</div>")

    h.append("<h2>Runs against checks</h2><table class='matrix'><tr><th>rig</th><th>run</th><th>started</th>"
             "<th>kind</th><th>overall</th>")
    h.extend(f"<th class='v'>{escape(c)}</th>" for c in report.columns)
    h.append("</tr>")
    abbrev = {"pass": "P", "fail": "F", "inconclusive": "I", "not_applicable": "n/a"}
    for r in report.runs:
        h.append(f"<tr><td>{escape(r.rig)}</td><td>{link(r.run_id)}</td><td>{_when(r.start_ns)}</td>"
                 f"<td>{escape(r.kind or '-')}</td><td class='{r.status}'>{r.status}</td>")
        h.extend(f"<td class='{r.cells[c]}'>{abbrev[r.cells[c]]}</td>" if c in r.cells else "<td></td>"
                 for c in report.columns)
        h.append("</tr>")
    h.append("</table><p class='meta'>P pass · F fail · I inconclusive (data present, cannot decide) · "
             "n/a not applicable (the run lacks the signals the check reads, or the scan was taken with another "
             "protocol than the paper's) · blank: not run for the kind. "
             f"Drift rule: {escape(json.dumps(report.options.get('drift', {})))}. "
             f"Validated by the {escape(str(report.options.get('executor') or 'unrecorded'))} executor.</p>"
             "</body></html>")
    return "".join(h)


def to_junit(report: Report) -> str:
    """JUnit XML: a suite 'regressions' first, then one suite per rig (case = run / check)."""
    root = ET.Element("testsuites", name=f"mrlab nightly {report.date}")
    reg = ET.SubElement(root, "testsuite", name="regressions", tests=str(max(len(report.regressions), 1)),
                        failures=str(len(report.regressions)), errors="0", skipped="0", timestamp=report.created_at)
    if report.regressions:
        for g in report.regressions:
            case = ET.SubElement(reg, "testcase", classname=f"{g.rig}.{g.run_id}", name=f"{g.check_id} ({g.kind})")
            ET.SubElement(case, "failure", message=g.reason, type=g.kind).text = (
                f"value {g.value} reference {g.reference} {g.unit}; new={g.new}; viewer {report.viewer_url(g.run_id)}")
    else:
        ET.SubElement(reg, "testcase", classname="nightly", name="no regression")
    by_rig: dict[str, list] = {}
    for r in report.runs:
        by_rig.setdefault(r.rig, []).append(r)
    for rig, runs in sorted(by_rig.items()):
        suite = ET.SubElement(root, "testsuite", name=rig, timestamp=report.created_at)
        n = fails = errs = skips = 0
        for r in runs:
            if r.status == "error":
                n += 1
                errs += 1
                case = ET.SubElement(suite, "testcase", classname=f"{rig}.{r.run_id}", name="validation")
                ET.SubElement(case, "error", message=r.error or "not validated").text = r.error or ""
                continue
            for col, status in sorted(r.cells.items()):
                n += 1
                case = ET.SubElement(suite, "testcase", classname=f"{rig}.{r.run_id}", name=col)
                if status == "fail":
                    fails += 1
                    ET.SubElement(case, "failure", message=f"{col} failed", type="out_of_spec")
                elif status in ("inconclusive", "not_applicable"):
                    skips += 1
                    ET.SubElement(case, "skipped", message=f"{col} {status.replace('_', ' ')}")
        suite.set("tests", str(n))
        suite.set("failures", str(fails))
        suite.set("errors", str(errs))
        suite.set("skipped", str(skips))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


RENDERERS = {"html": to_html, "json": to_json, "junit": to_junit}


def parse_formats(text: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """'html,json,junit' -> a validated tuple (ValueError naming the bad format)."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[str] = []
    for f in (x.strip().lower() for x in items):
        if not f:
            continue
        if f not in FORMATS:
            raise ValueError(f"format: unknown report format {f!r}; formats are {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    if not out:
        raise ValueError("format: give at least one of html, json, junit")
    return tuple(out)
