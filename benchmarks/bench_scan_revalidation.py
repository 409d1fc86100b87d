"""Benchmark: re-validating a scan run in a fresh process, from the evidence its MCAP
keeps (`scan.evidence`, what `Validator` does now) against parsing and analysing its
DICOM upload again (what it did before), paired in the same run.

A baseline and an in-bore scan of the shared GE pair (../shared/data/mr_snr) are
ingested once; each round clears the in-memory analyses (what a new process has) and
re-validates the in-bore run (`force=True`: its own and its baseline's analysis) both
ways. Wall and CPU seconds of the process are printed; the ratio is evidence / parse.

Run: .venv/bin/python benchmarks/bench_scan_revalidation.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import io
import time
import zipfile
from pathlib import Path

import harness as h

import mrlab.ingest.scan as ingest_scan
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
GE = ROOT / ".." / "shared" / "data" / "mr_snr" / "GE"


def zip_of(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3 if h.quick() else 7)
    args = ap.parse_args()
    if not GE.is_dir():
        print(f"skipped: {GE} is not present")
        return 0
    pair = {p.name: p.read_bytes() for p in sorted(GE.glob("*.dcm"))}
    with h.tempdir() as tmp:
        svc = Services(Settings(data_dir=tmp / "data", auto_validate=False))
        try:
            (tmp / "baseline.zip").write_bytes(zip_of(pair))
            (tmp / "in_bore.zip").write_bytes(zip_of({f"bore_{k}": v for k, v in pair.items()}))  # other bytes
            base = svc.ingest_now(svc.ingestor.accept_path(tmp / "baseline.zip"),
                                  RunMeta(rig="scanner-1", configuration="baseline"))
            robot = svc.ingest_now(svc.ingestor.accept_path(tmp / "in_bore.zip"),
                                   RunMeta(rig="scanner-1", configuration="in_bore", baseline_run=base.run_id))
            evidence_path = ingest_scan.analysis_of_run

            def parse_upload(path, configuration, upload):  # the validation before the evidence was kept
                up_path, name = upload()
                return ingest_scan.analyse_upload(up_path, name, configuration), ""

            cpu = {"evidence": [], "parse": []}

            def revalidate(how: str) -> float:
                ingest_scan._ANALYSES.clear()  # a fresh process: nothing in memory
                ingest_scan.analysis_of_run = evidence_path if how == "evidence" else parse_upload
                try:
                    t0, c0 = time.perf_counter(), time.process_time()
                    svc.validator.validate(robot.run_id, force=True)
                    cpu[how].append(time.process_time() - c0)
                    return time.perf_counter() - t0
                finally:
                    ingest_scan.analysis_of_run = evidence_path

            revalidate("evidence"), revalidate("parse")  # warm imports and the spec cache
            cpu = {"evidence": [], "parse": []}
            p = h.paired(lambda i: revalidate("evidence"), lambda i: revalidate("parse"), repeats=args.repeats)
        finally:
            svc.shutdown()
    print(h.load())
    print(f"re-validate in_bore (+ its baseline) from the MCAP evidence: best {min(p.target_s) * 1e3:.1f} ms, "
          f"median CPU {sorted(cpu['evidence'])[len(cpu['evidence']) // 2] * 1e3:.1f} ms")
    print(f"re-validate parsing both DICOM uploads again:             best {min(p.baseline_s) * 1e3:.1f} ms, "
          f"median CPU {sorted(cpu['parse'])[len(cpu['parse']) // 2] * 1e3:.1f} ms")
    h.ratio_row("scan re-validation in a fresh process: evidence from the MCAP vs parsing the DICOM uploads",
                p, "<", 1.0, measured=f"best {min(p.target_s) * 1e3:.0f} ms vs {min(p.baseline_s) * 1e3:.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
