"""Message records for many samples at once (pure numpy): one structured row per sample
holding the records of every topic on that time base (each carrying only the fields
given: absent fields are left out), and the log-time merge of rows
from several time bases into one buffer of records."""

from __future__ import annotations

import numpy as np
from mcap.opcode import Opcode

from mrlab.schemas import TopicSpec
from mrlab.store.mcap import records as rec


def sample_rows(t: np.ndarray, items: list[tuple[int, TopicSpec, dict, np.ndarray]]) -> tuple[np.ndarray, list[int]]:
    """(n, R) uint8: row i is the Message records of sample i of each (channel id, spec,
    columns, sequences) item, back to back; also each record's offset within a row.
    The bytes every row shares (opcodes, lengths, channel ids, field tags) are one
    template row broadcast; then only sequences, times and values are written."""
    n = t.size
    fields: list = []
    rel: list[int] = []
    pos = 0
    layouts = [spec.layout(cols) for _, spec, cols, _ in items]  # only the fields given
    for k, dt in enumerate(layouts):
        fields += [
            (f"o{k}", "u1"),
            (f"l{k}", "<u8"),
            (f"c{k}", "<u2"),
            (f"s{k}", "<u4"),
            (f"t{k}", "<u8"),
            (f"p{k}", "<u8"),
        ] + ([(f"d{k}", dt)] if dt.itemsize else [])
        rel.append(pos)
        pos += rec.MESSAGE_HEADER + dt.itemsize
    dtype = np.dtype(fields)  # packed: structured dtypes are unaligned
    template = np.zeros(1, dtype=dtype)
    for k, ((cid, spec, cols, _), dt) in enumerate(zip(items, layouts, strict=True)):
        template[f"o{k}"] = Opcode.MESSAGE
        template[f"l{k}"] = rec.MESSAGE_HEADER - rec.RECORD_PREFIX + dt.itemsize
        template[f"c{k}"] = cid
        if dt.itemsize:  # the tags, from a one-message encoding (zero values)
            template[f"d{k}"] = spec.encode_columns({c: np.zeros(1) for c in cols}, 1).view(dt)[0]
    row = np.empty(n, dtype=dtype)
    out = row.view(np.uint8).reshape(n, pos)
    out[...] = template.view(np.uint8)
    tu = t.view(np.uint64) if t.dtype == np.int64 else t.astype(np.uint64)  # the same bits as astype, no copy
    for k, ((_, spec, cols, seq), dt) in enumerate(zip(items, layouts, strict=True)):
        row[f"s{k}"] = seq
        row[f"t{k}"] = tu
        row[f"p{k}"] = tu
        if dt.itemsize:
            spec.encode_into(row[f"d{k}"], cols, tags=False)
    return out, rel


def interleave(groups: list[tuple[np.ndarray, list[int], np.ndarray, list[int]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Merge the rows of several time bases by log time (stable: ties keep group order).

    `groups`: (t, channel ids, rows, record offsets in a row) per time base. Returns the
    record buffer and, per record in file order, its offset, channel id and log time."""
    if len(groups) == 1:
        t, cids, rows, rel = groups[0]
        n, width = rows.shape
        offs = (np.arange(n, dtype=np.int64)[:, None] * width + np.asarray(rel, dtype=np.int64)[None, :]).ravel()
        ch = np.tile(np.asarray(cids, dtype=np.uint16), n)
        return rows.reshape(-1), offs, ch, np.repeat(t.astype(np.uint64), len(cids))
    t_all = np.concatenate([g[0] for g in groups])
    width_all = np.concatenate([np.full(g[0].size, g[2].shape[1], dtype=np.int64) for g in groups])
    order = np.argsort(t_all, kind="stable")
    starts_sorted = np.concatenate(([0], np.cumsum(width_all[order])[:-1]))
    row_start = np.empty_like(starts_sorted)
    row_start[order] = starts_sorted
    buf = _gather_runs(groups, order)
    offs_l, ch_l, t_l = [], [], []
    base = 0
    for t, cids, rows, rel in groups:
        n, width = rows.shape
        rs = row_start[base : base + n]
        base += n
        offs_l.append((rs[:, None] + np.asarray(rel, dtype=np.int64)[None, :]).ravel())
        ch_l.append(np.tile(np.asarray(cids, dtype=np.uint16), n))
        t_l.append(np.repeat(t.astype(np.uint64), len(cids)))
    offs = np.concatenate(offs_l)
    by_off = np.argsort(offs, kind="stable")
    return buf, offs[by_off], np.concatenate(ch_l)[by_off], np.concatenate(t_l)[by_off]


def _gather_runs(groups: list[tuple[np.ndarray, list[int], np.ndarray, list[int]]], order: np.ndarray) -> np.ndarray:
    """The rows of all groups back to back in `order` (indices into the groups' rows
    concatenated), copied as runs of consecutive rows of one group: a 1 kHz time base
    beside a 100 Hz one is a few runs per IMU sample, where a per-byte scatter index
    (n rows x width int64) cost seconds per minute of a simulated run."""
    sizes = [g[2].shape[0] for g in groups]
    gid = np.repeat(np.arange(len(groups), dtype=np.int64), sizes)[order]
    local = (np.arange(order.size, dtype=np.int64) - np.repeat(np.cumsum([0] + sizes[:-1]), sizes))[order]
    brk = np.flatnonzero((np.diff(gid) != 0) | (np.diff(local) != 1)) + 1
    starts = np.concatenate(([0], brk)).tolist()
    ends = np.concatenate((brk, [order.size])).tolist()
    rows = [g[2] for g in groups]
    g_at, l_at = gid.tolist(), local.tolist()
    pieces = [rows[g_at[a]][l_at[a]: l_at[a] + (b - a)].reshape(-1) for a, b in zip(starts, ends)]
    return np.concatenate(pieces) if pieces else np.empty(0, dtype=np.uint8)
