"""Trend plots as inline SVG text, plain Python: a key metric's values over time, its spec
pass band shaded, the trailing median dashed, flagged points ringed in red. No scripts,
no external resources: the report opens offline."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from html import escape

from mrlab.report.content import Trend

COLORS = {"pass": "#2e7d32", "fail": "#c62828", "inconclusive": "#9e9e9e", "not_applicable": "#e0e0e0"}


def _ticks(lo: float, hi: float, n: int = 4) -> list[float]:
    """About n 'nice' tick values covering [lo, hi]."""
    span = hi - lo
    if not span > 0:
        return [lo]
    raw = span / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=raw)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]


def _day(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).strftime("%m-%d %H:%M")


def trend_svg(trend: Trend, *, width: int = 560, height: int = 220, viewer=None) -> str:
    """The trend as an <svg> element; `viewer(run_id) -> url` links each point."""
    if width < 200 or height < 120:
        raise ValueError(f"plot size must be at least 200 x 120 px, got {width} x {height}")
    left, right, top, bottom = 64, 16, 26, 36
    pw, ph = width - left - right, height - top - bottom
    pts = [(p, p.value) for p in trend.points if p.value is not None and math.isfinite(p.value)]
    k = trend.scale
    ys = [v * k for _, v in pts] + [p.median * k for p in trend.points if p.median is not None]
    band = trend.band
    edges = [] if band is None else [x * k for x in (band.accept_lo, band.accept_hi, band.lo, band.hi) if math.isfinite(x)]
    lo, hi = (min(ys + edges), max(ys + edges)) if ys or edges else (0.0, 1.0)
    if not hi > lo:
        lo, hi = lo - (abs(lo) or 1.0) * 0.1, hi + (abs(hi) or 1.0) * 0.1
    pad = 0.08 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    ts = [p.start_ns for p in trend.points] or [0]
    t0, t1 = min(ts), max(ts)
    if t1 <= t0:
        t0, t1 = t0 - 43_200 * 10**9, t1 + 43_200 * 10**9

    def X(t: int) -> float:
        return left + pw * (t - t0) / (t1 - t0)

    def Y(v: float) -> float:
        return top + ph * (1 - (min(max(v, lo), hi) - lo) / (hi - lo))

    title = f"{trend.label} [{trend.display_unit}]"
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
           f'role="img" aria-label="{escape(title)}, rig {escape(trend.rig)}">',
           f'<text x="{left}" y="16" font-size="13" font-weight="600">{escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="#fafafa" stroke="#bbb"/>']
    if band is not None:
        a_lo = band.accept_lo * k if math.isfinite(band.accept_lo) else lo
        a_hi = band.accept_hi * k if math.isfinite(band.accept_hi) else hi
        if a_hi > lo and a_lo < hi:
            y_top, y_bot = Y(a_hi), Y(a_lo)
            out.append(f'<rect x="{left}" y="{y_top:.1f}" width="{pw}" height="{max(y_bot - y_top, 0):.1f}" '
                       f'fill="#e8f5e9"><title>spec band {a_lo:.4g}..{a_hi:.4g} {escape(trend.display_unit)} '
                       f'(with tolerance)</title></rect>')
        for edge in (band.lo, band.hi):
            if math.isfinite(edge) and lo < edge * k < hi:
                out.append(f'<line x1="{left}" x2="{left + pw}" y1="{Y(edge * k):.1f}" y2="{Y(edge * k):.1f}" '
                           f'stroke="#66bb6a" stroke-dasharray="4 3"/>')
    for v in _ticks(lo, hi):
        out.append(f'<text x="{left - 6}" y="{Y(v) + 4:.1f}" font-size="10" text-anchor="end">{v:.3g}</text>')
    out.append(f'<text x="{left}" y="{height - 12}" font-size="10">{_day(t0)}</text>')
    out.append(f'<text x="{left + pw}" y="{height - 12}" font-size="10" text-anchor="end">{_day(t1)} UTC</text>')
    med = [(X(p.start_ns), Y(p.median * k)) for p in trend.points if p.median is not None]
    if len(med) > 1:
        path = " ".join(f"{x:.1f},{y:.1f}" for x, y in med)
        out.append(f'<polyline points="{path}" fill="none" stroke="#757575" stroke-dasharray="5 4"/>')
    if len(pts) > 1:
        path = " ".join(f"{X(p.start_ns):.1f},{Y(v * k):.1f}" for p, v in pts)
        out.append(f'<polyline points="{path}" fill="none" stroke="#1565c0" stroke-width="1.2"/>')
    for p, v in pts:
        x, y = X(p.start_ns), Y(v * k)
        dot = (f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3.2" fill="{COLORS.get(p.status, "#000")}">'
               f'<title>{escape(p.run_id)}: {v * k:.4g} {escape(trend.display_unit)} ({p.status})</title></circle>')
        if viewer is not None:
            dot = f'<a href="{escape(viewer(p.run_id))}">{dot}</a>'
        out.append(dot)
        if p.flagged:
            out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="7" fill="none" stroke="#c62828" stroke-width="2"/>')
    out.append("</svg>")
    return "".join(out)
