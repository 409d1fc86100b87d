"""Rig-style CSV files and their way into the validation engine through the real ingest
edge: columns `<signal>_<unit>` in any order and unit, parsed by `ingest.sources`, mapped
and converted to SI by `ingest.columns` / `ingest.tabular`, metadata through `RunMeta`."""

from __future__ import annotations

import io
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mrlab import units
from mrlab.ingest.columns import map_columns
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.sources import TABULAR, detect_format, open_source
from mrlab.ingest.tabular import TimeBase, iter_frames
from mrlab.signals import RunSignals, TopicFrame

EPOCH_NS = 1_750_000_000_000_000_000  # the clock epoch generated logs are placed at

# units a rig might log each SI quantity in (the generator picks one per column)
UNIT_CHOICES: dict[str, tuple[str, ...]] = {
    "m": ("mm", "m", "um", "in"),
    "pa": ("psi", "kpa", "pa", "bar"),
    "n": ("N", "mN", "lbf"),
    "rad": ("deg", "rad", "mrad"),
    "1": ("1",),
}
TIME_UNITS = ("s", "ms")


def write_csv(t_s: np.ndarray, columns: Mapping[str, np.ndarray], *, rng: np.random.Generator,
              si_units: Mapping[str, str], vary: bool = True) -> bytes:
    """CSV bytes with a time column and one `<signal>_<unit>` column per signal (SI values
    in, converted to the unit chosen). With `vary`, units and column order are drawn from
    `rng` (time first or not), as different rigs write them; else SI and the given order."""
    tu = str(rng.choice(TIME_UNITS)) if vary else "s"
    cols: list[tuple[str, np.ndarray]] = [(f"t_{tu}", np.asarray(t_s) / units.factor(tu))]
    for name, vals in columns.items():
        si = si_units[name]
        u = str(rng.choice(UNIT_CHOICES.get(si, (si,)))) if vary else si
        head = name if u == "1" else f"{name}_{u}"
        cols.append((head, units.from_si(np.asarray(vals, dtype=np.float64), u) if u != "1" else np.asarray(vals, float)))
    if vary:
        order = rng.permutation(len(cols))
        cols = [cols[i] for i in order]
    import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used
    import pyarrow.csv as pc  # deferred: start-up time (issue 19), loads pyarrow only when used

    table = pa.table({h: v for h, v in cols})
    buf = io.BytesIO()
    pc.write_csv(table, buf, write_options=pc.WriteOptions(quoting_style="none"))
    return buf.getvalue()


def run_from_upload(data: bytes, filename: str, metadata: Mapping[str, Any]) -> RunSignals:
    """Parse an uploaded tabular file as the service does (format detection, column
    mapping, SI conversion, per-sample checks) into RunSignals with the run metadata.

    Metadata keys the upload form knows go through `RunMeta` (validated, SI); others are
    kept as given (keys another part of the project accepts, e.g. angle_feedback_on_s)."""
    known = {k: v for k, v in metadata.items() if k in RunMeta.model_fields}
    extra = {k: str(v) for k, v in metadata.items() if k not in RunMeta.model_fields}
    meta = RunMeta(**{"rig": "accuracy-suite", **known})
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / filename
        path.write_bytes(data)
        fmt = detect_format(path, filename)
        if fmt not in TABULAR:
            raise ValueError(f"{filename}: format {fmt!r} is not tabular; the accuracy suite reads tabular logs")
        source = open_source(path, fmt, filename)
        maps = map_columns(source.names, file=filename)
        tb = TimeBase(meta.clock_epoch_ns, default_epoch_ns=EPOCH_NS)
        parts: dict[str, list[TopicFrame]] = {}
        for frames in iter_frames(source, maps, file=filename, timebase=tb):
            for topic, fr in frames.items():
                parts.setdefault(topic, []).append(fr)
    topics = {}
    for topic, frs in parts.items():
        names = frs[0].columns.keys()
        topics[topic] = TopicFrame(np.concatenate([f.t_ns for f in frs]),
                                   {k: np.concatenate([f.columns[k] for f in frs]) for k in names})
    md = {**meta.as_metadata(), **extra, "clock_epoch_ns": str(tb.t0_ns)}
    return RunSignals(topics=topics, t0_ns=int(tb.t0_ns or 0), metadata=md)
