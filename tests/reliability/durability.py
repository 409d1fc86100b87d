"""Shared checks of the reliability suite: what the data folder holds (by content),
whether the catalog and its files agree, and a child process that dies at a fault point."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from collections import Counter
from pathlib import Path

from sqlalchemy import select

CHILD = textwrap.dedent("""
    import json, sys, time
    from pathlib import Path
    from mrlab.ingest.meta import RunMeta
    from mrlab.services import Services
    from mrlab.settings import Settings

    data, src, how = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    svc = Services(Settings(data_dir=data, auto_validate=True))
    up = svc.ingestor.accept_path(src)
    if how == "later":
        jid = svc.ingest_later(up, RunMeta(rig="bench-a"))
        while svc.job(jid).status not in ("done", "failed"):
            time.sleep(0.02)
        print(json.dumps({"job": jid, "run": svc.job(jid).run_id}))
    else:
        res = svc.ingest_now(up, RunMeta(rig="bench-a"))
        print(json.dumps({"run": res.run_id, "created": res.created, "warnings": res.warnings}))
    svc.shutdown()
""")


def contents(data: Path) -> Counter:
    """SHA-256 of every run, upload and quarantined file (where it sits does not matter)."""
    out: Counter = Counter()
    for sub in ("runs", "uploads", "quarantine"):
        d = data / sub
        if d.is_dir():
            for p in d.rglob("*"):
                if p.is_file() and not p.name.endswith(".verdicts.mcap"):
                    out[hashlib.sha256(p.read_bytes()).hexdigest()] += 1
    return out


def lost(before: Counter, after: Counter) -> int:
    """Files whose bytes were in the folder before and are nowhere after."""
    return sum((before - after).values())


def catalog_matches_files(svc) -> list[str]:
    """Every run row against its file: present, same size, same first time and count."""
    from mrlab.store.catalog.tables import Run
    from mrlab.store.mcap.reader import read_summary

    problems = []
    with svc.catalog.session() as s:
        runs = list(s.scalars(select(Run)))
    for r in runs:
        p = svc.store.data_dir / r.mcap_path
        if not p.is_file():
            problems.append(f"{r.id}: no file")
            continue
        summ = read_summary(p)
        if p.stat().st_size != r.mcap_bytes or summ.start_ns != r.start_ns or summ.message_count != r.message_count:
            problems.append(f"{r.id}: catalog ({r.mcap_bytes} B, {r.start_ns}, {r.message_count}) vs file "
                            f"({p.stat().st_size} B, {summ.start_ns}, {summ.message_count})")
    return problems


def die_at(point: str, data: Path, src: Path, how: str = "now", timeout_s: float = 240) -> subprocess.CompletedProcess:
    """Run an ingest in a child process that kill -9s itself at `point`."""
    env = {**os.environ, "MRLAB_FAULT": point}
    return subprocess.run([sys.executable, "-c", CHILD, str(data), str(src), how], env=env, capture_output=True,
                          text=True, timeout=timeout_s)
