"""Plain-text tables for the terminal: a run's header and its scan results.

The scan record (`RunOut.scan`) is rendered generically, so fields added to the summary
show up without a change here: a mapping of scalars becomes `key  value` lines, a
mapping of mappings (methods -> figures) or a list of mappings (ROIs) a table with one
row each. Lengths in metres (`*_m`) are shown in mm, the unit a QA physicist reads."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

_INDENT = "  "


def fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.5g}"
    if isinstance(v, (list, tuple)) and all(not isinstance(x, (dict, list, tuple)) for x in v):
        return ", ".join(fmt(x) for x in v) if v else "-"
    return str(v)


def _display(key: str, v: Any) -> tuple[str, Any]:
    """SI names to display names: `*_m` lengths in mm (values scaled)."""
    if key.endswith("_m") and isinstance(v, (int, float)) and not isinstance(v, bool):
        return key[:-2] + "_mm", v * 1e3
    if key.endswith("_m") and isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
        return key[:-2] + "_mm", [x * 1e3 for x in v]
    if key.endswith("_m") and isinstance(v, dict) and all(isinstance(x, (int, float)) or x is None for x in v.values()):
        return key[:-2] + "_mm", {k: (None if x is None else x * 1e3) for k, x in v.items()}
    return key, v


def _scalar(v: Any) -> bool:
    return not isinstance(v, (dict, list, tuple)) or (
        isinstance(v, (list, tuple)) and all(not isinstance(x, (dict, list, tuple)) for x in v))


def grid(rows: list[list[str]], header: list[str], indent: str = "") -> list[str]:
    """Left-aligned columns, a header row and a rule."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(header), indent + "  ".join("-" * w for w in widths), *(line(r) for r in rows)]


def _table_of(items: Iterable[tuple[str, Mapping]], first: str, indent: str) -> list[str]:
    items = list(items)
    cols: list[str] = []
    for _, d in items:
        for k, v in d.items():
            name, _ = _display(k, v)
            if _scalar(v) and name not in cols:
                cols.append(name)
    rows = []
    for label, d in items:
        shown = dict(_display(k, v) for k, v in d.items())
        if label.endswith("_m") and all(isinstance(x, (int, float)) or x is None for x in d.values()):
            label, shown = label[:-2] + "_mm", {k: (None if x is None else x * 1e3) for k, x in d.items()}
        rows.append([label] + [fmt(shown.get(c)) for c in cols])
    out = grid(rows, [first] + cols, indent)
    for label, d in items:  # nested parts of a row (a method's ROIs): a table under it
        for k, v in d.items():
            if not _scalar(v):
                out.append(f"{indent}{label} {k}:")
                out.extend(render(v, indent + _INDENT))
    return out


def render(obj: Any, indent: str = "") -> list[str]:
    """Lines for any JSON value, as described in the module docstring."""
    if isinstance(obj, list):
        if obj and all(isinstance(x, dict) for x in obj):
            return _table_of(((str(i + 1), x) for i, x in enumerate(obj)), "#", indent)
        return [indent + fmt(x) if _scalar(x) else "\n".join(render(x, indent)) for x in obj] or [indent + "-"]
    if not isinstance(obj, dict):
        return [indent + fmt(obj)]
    out: list[str] = []
    scalars = [(_display(k, v)) for k, v in obj.items() if _scalar(v)]
    width = max((len(k) for k, _ in scalars), default=0)
    out.extend(f"{indent}{k.ljust(width)}  {fmt(v)}" for k, v in scalars)
    for k, v in obj.items():
        if _scalar(v):
            continue
        name, v = _display(k, v)
        if not v:
            out.append(f"{indent}{name}:  -")
            continue
        out.append(f"{indent}{name}:")
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
            out.extend(_table_of(v.items(), k.rstrip("s") or k, indent + _INDENT))
        else:
            out.extend(render(v, indent + _INDENT))
    return out


def snr_overview(scan: Mapping[str, Any]) -> list[str]:
    """One row per SNR figure: each image's smoothed and single-image SNR, each pair's
    subtraction SNR, stored and rescaled values (details follow in the full record)."""
    rows = []

    def add(where: str, r: Any, centre: tuple) -> None:
        if isinstance(r, dict) and r.get("snr") is not None:
            rows.append([where, str(r.get("method", "?")), str(r.get("pixel_values", "?")), fmt(r.get("snr")),
                         fmt(r.get("snr_normalised")), fmt(r.get("normalisation_factor")),
                         f"{fmt(centre[0])}, {fmt(centre[1])}"])

    for im in scan.get("images") or []:
        for key in ("smoothed", "smoothed_rescaled", "single_image"):
            add(str(im.get("source", "?")), im.get(key), (im.get("centre_row_px"), im.get("centre_col_px")))
    for p in scan.get("pairs") or []:
        for key in ("subtraction", "subtraction_rescaled"):
            add(f"{p.get('signal_source', '?')} - {p.get('second_source', '?')}", p.get(key),
                (p.get("centre_row_px"), p.get("centre_col_px")))
    if not rows:
        return []
    return grid(rows, ["image / pair", "method", "values", "SNR", "SNR normalised", "factor", "centre (row, col) px"],
                _INDENT)


def run_lines(run: Mapping[str, Any], *, created: bool | None = None, warnings: Iterable[str] = ()) -> list[str]:
    """A run for the terminal: who, what, when, verdict, then its scan results if any."""
    head = {"run": run.get("id"), "rig": run.get("rig"), "kind": run.get("kind"), "source": run.get("source"),
            "verdict": run.get("verdict"), "duration_s": run.get("duration_s"),
            "messages": run.get("message_count")}
    if created is not None:
        head["created"] = created
    out = render(head)
    topics = [f"{c['topic']} ({c['message_count']})" for c in run.get("channels", [])]
    out.append(f"topics    {', '.join(topics) or '-'}")
    scan = run.get("scan")
    if scan:
        out.append("")
        out.append(f"scan: {scan.get('scanner', '?')}, coil {scan.get('coil') or '-'}, "
                   f"{scan.get('configuration', '?')}")
        out.extend(snr_overview(scan))
        out.append("")
        out.append("scan results (all figures)")
        out.extend(render(scan, _INDENT))
    warnings = list(warnings)
    if warnings:
        out.append("")
        out.append("warnings")
        out.extend(f"{_INDENT}- {w}" for w in warnings)
    return out
