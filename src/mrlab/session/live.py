"""Optional live view in a Rerun viewer over gRPC, fed from the recorder thread (never
the control loop): each drained block goes out as columns (`rr.send_columns`), one entity
per topic, on the session's own recording stream."""

from __future__ import annotations

from typing import Callable

import numpy as np

from mrlab.session.recorder import COLUMNS


def rerun_sink(url: str, session_id: str, signals: tuple[str, ...], *, blueprint=None) -> Callable:
    """A recorder sink streaming to the viewer at `url` (e.g. rerun+http://127.0.0.1:9876/proxy)."""
    import rerun as rr

    rec = rr.RecordingStream("mrlab_session", recording_id=session_id)
    rec.connect_grpc(url, default_blueprint=blueprint)
    return columns_sink(rec, signals)


def columns_sink(rec, signals: tuple[str, ...]) -> Callable[[np.ndarray, np.ndarray], None]:
    """Sink writing blocks (t_ns, ring values) to the RecordingStream `rec`: entity = the
    topic, one series per signal, timeline 'time' (timestamps). `sink.close()` flushes."""
    import rerun as rr

    from mrlab.schemas import registry

    reg = registry()
    groups: dict[str, list[int]] = {}
    for name in signals:
        groups.setdefault(reg.signals[name][0].topic, []).append(COLUMNS.index(name))
    for topic, cols in groups.items():
        rec.log(topic, rr.SeriesLines(names=[COLUMNS[j] for j in cols]), static=True)

    def sink(t_ns: np.ndarray, values: np.ndarray) -> None:
        times = rr.TimeColumn("time", timestamp=t_ns.astype("datetime64[ns]"))
        for topic, cols in groups.items():
            rec.send_columns(topic, indexes=[times], columns=rr.Scalars.columns(scalars=values[:, cols]))

    def close() -> None:
        rec.flush()
        rec.disconnect()

    sink.close = close  # type: ignore[attr-defined]
    sink.recording = rec  # type: ignore[attr-defined]
    return sink
