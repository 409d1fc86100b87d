"""The reproduction report: per published figure and line length, the paper's value, the
simulated distribution over Monte Carlo draws, the agreement band, whether the figure was
a calibration target or a prediction; JSON and a self-contained HTML page."""

from __future__ import annotations

import html
import math
import time
from collections import defaultdict
from typing import Any

from mrlab.protocols import PROTOCOLS
from mrlab.reproduce.figures import Figure, calibrated_figures, calibration_ids, held_out, load_figures
from mrlab.reproduce.montecarlo import PAPER_LENGTHS_FT, Observation, distribution, run_tasks, tasks
from mrlab.reproduce.sampling import draw, sampled_names
from mrlab.validate import load_spec


def summarise(observations: list[Observation], figures: list[Figure] | None = None) -> dict[str, dict[float, Any]]:
    """check_id -> length_ft -> Distribution over the draws (every verdict measured, not
    only the published figures: `mrlab simulate --monte-carlo` reports them all)."""
    vals: dict[str, dict[float, list]] = defaultdict(lambda: defaultdict(list))
    for o in observations:
        for cid, (v, st) in o.values.items():
            vals[cid][o.length_ft].append((v, st))
    wanted = None if figures is None else {f.check_id for f in figures}
    return {cid: {L: distribution([v for v, _ in xs], [s for _, s in xs]) for L, xs in by_len.items()}
            for cid, by_len in vals.items() if wanted is None or cid in wanted}


def reproduce(*, n_draws: int = 3, lengths_ft=PAPER_LENGTHS_FT, protocols=None, seed: int = 0, workers: int = 2,
              spec=None, progress=None) -> dict[str, Any]:
    """Run every protocol at every length on `n_draws` parameter draws; the report as a dict."""
    spec = spec if spec is not None else load_spec()
    figures = load_figures(spec)
    protocols = tuple(protocols) if protocols else tuple(p.name for p in PROTOCOLS)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    todo = tasks(protocols, lengths_ft, draw(n_draws, seed), seed)
    obs = run_tasks(todo, workers, progress)
    wall = time.perf_counter() - t0
    dist = summarise(obs, figures)
    rows = []
    for f in figures:
        for L in sorted(lengths_ft):
            d = dist.get(f.check_id, {}).get(float(L))
            published = L in f.lengths_ft
            rows.append({
                "check_id": f.check_id, "spec_id": f.spec_id, "unit": f.unit, "length_ft": L,
                "paper": f.paper if published else None,
                "band": [f.lo, f.hi] if published and f.lo is not None else None,
                "published_at_ft": list(f.lengths_ft),
                "role": f.role if published else "prediction (length trend)",
                "simulated": d.to_dict() if d else None,
                "agreement": (f.agreement(d.median, d.p5, d.p95) if published and d and d.n else
                              ("not measured" if not d or not d.n else "no published value at this length")),
                "note": f.note,
            })
    cited = calibration_ids()
    return {
        "title": "Reproduction of the paper's figures on the simulator",
        "spec_version": spec.version,
        "n_draws": n_draws, "seed": seed, "lengths_ft": list(lengths_ft), "protocols": list(protocols),
        "n_runs": len(todo) + sum(1 for t in todo if t.protocol == "penetration"),
        "sampled_parameters": list(sampled_names()),
        "calibration_targets": {k: v for k, v in sorted(cited.items())},
        "calibrated_figures": {k: v for k, v in sorted(calibrated_figures().items())},
        "held_out": list(held_out()),
        "figures": rows,
        "errors": [{"protocol": o.protocol, "length_ft": o.length_ft, "draw": o.draw, "error": o.error}
                   for o in obs if o.error],
        "timing": {"wall_s": wall, "cpu_s_main": time.process_time() - cpu0, "workers": workers,
                   "task_s_sum": sum(o.seconds for o in obs), "task_cpu_s_sum": sum(o.cpu_s for o in obs)},
        "summary": _counts(rows),
    }


def _counts(rows: list[dict]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        if r["paper"] is None:
            continue
        c = out.setdefault(r["role"], {})
        c[r["agreement"]] = c.get(r["agreement"], 0) + 1
    return out


def _fmt(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def render_html(rep: dict[str, Any]) -> str:
    """A self-contained page: the summary, then one table row per figure and length."""
    e = html.escape
    colour = {"inside": "#cfc", "overlaps": "#ffc", "outside": "#fcc"}
    head = ("<tr><th>figure</th><th>SPECS</th><th>line (ft)</th><th>role</th><th>paper</th><th>band</th>"
            "<th>median</th><th>5-95 %</th><th>n</th><th>agreement</th><th>note</th></tr>")
    body = []
    for r in rep["figures"]:
        d = r["simulated"] or {}
        band = "-" if not r["band"] else f"{_fmt(r['band'][0])} .. {_fmt(r['band'][1])}"
        bg = colour.get(r["agreement"], "#fff")
        body.append(
            f"<tr style='background:{bg}'><td><code>{e(r['check_id'])}</code></td><td>{e(r['spec_id'])}</td>"
            f"<td>{r['length_ft']:g}</td><td>{e(r['role'])}</td><td>{_fmt(r['paper'])} {e(r['unit'])}</td>"
            f"<td>{band}</td><td>{_fmt(d.get('median'))}</td><td>{_fmt(d.get('p5'))} .. {_fmt(d.get('p95'))}</td>"
            f"<td>{d.get('n', 0)}</td><td>{e(r['agreement'])}</td><td>{e(r['note'])}</td></tr>")
    summ = "".join(f"<li>{e(role)}: {e(', '.join(f'{k} {v}' for k, v in sorted(c.items())))}</li>"
                   for role, c in sorted(rep["summary"].items()))
    cal = ", ".join(f"{k} ({', '.join(v)})" for k, v in rep["calibration_targets"].items())
    errs = "".join(f"<li>{e(str(x))}</li>" for x in rep["errors"]) or "<li>none</li>"
    t = rep["timing"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>{e(rep['title'])}</title>
<style>body{{font-family:sans-serif;margin:1.5em}}table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;font-size:90%}}</style>
</head><body><h1>{e(rep['title'])}</h1>
<p>Spec {e(rep['spec_version'])}; {rep['n_draws']} Monte Carlo draws of {len(rep['sampled_parameters'])} parameters
(uniform within their tolerances, Latin hypercube, seed {rep['seed']}; a tolerance is the paper's range where it gives one,
else an estimate no wider than keeps the nominal's calibrated figures in their bands: docs/simulator.md); line lengths {', '.join(f'{x:g}' for x in rep['lengths_ft'])} ft;
{rep['n_runs']} simulated runs in {t['wall_s']:.0f} s on {t['workers']} workers.</p>
<p>Agreement: <b>inside</b> = the simulated median lies in the two-sided band around the paper's value
(the [agreement] table of src/mrlab/sim/parameters.toml); <b>overlaps</b> = only the 5-95 % range meets it; <b>outside</b> = neither.</p>
<ul>{summ}</ul>
<p>Calibration targets (SPECS IDs a parameter of src/mrlab/sim/parameters.toml was set from): {e(cal)}.
Held out of calibration on purpose: {e(', '.join(rep['held_out']))}. Every figure at a line length other than the
one it was published for is a prediction of the length trend. A held-out figure outside its band is a prediction that
misses; the note column says why (e.g. C4 is a calibration target: the C3 experiment's path and operator
drift are unpublished).</p>
<table>{head}{''.join(body)}</table>
<h2>Errors</h2><ul>{errs}</ul></body></html>
"""
