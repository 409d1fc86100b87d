"""Benchmark: hazen's ACR analysis of an 11-slice series vs merely decoding its pixels.

Target: an ACR series of 11 slices analysed in under 1 s. Both measured in the same run,
interleaved (machines are noisy: compare the ratio, not absolutes). Inputs: the shared
ACR series (../shared/data/mr_acr: Siemens 256x256, GE 512x512, the multi-frame Sola file)
when present, else a synthetic 11-slice ACR series written from pydicom's MR_small header.

Run: .venv/bin/python benchmarks/bench_acr.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import harness as h
import numpy as np
import pydicom
from pydicom.data import get_testdata_file
from pydicom.uid import generate_uid

from mrlab.scan.acr.analysis import analyse_acr
from mrlab.scan.dicom import load_dicom
from mrlab.scan.hazen_centre import HAVE_CV2
from mrlab.scan.series import analyse_scan, group_series

ROOT = Path(__file__).resolve().parents[1]
ACR = ROOT / ".." / "shared" / "data" / "mr_acr"
TARGET_S = 1.0


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def interleaved(fns: dict[str, object], repeats: int) -> dict[str, np.ndarray]:
    """Each function once per round, round after round, so a load spike hits all alike."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: np.array(v) for k, v in times.items()}


def synthetic_series(folder: Path) -> list[Path]:
    """11 axial slices of a 190 mm disc (slice 1 with a ring) in MR_small's header."""
    ds = pydicom.dcmread(get_testdata_file("MR_small.dcm"))
    n, spacing = 256, 250 / 256
    yy, xx = np.mgrid[:n, :n].astype(np.float64)
    r = np.hypot(yy - 127.5, xx - 127.5) * spacing
    rng = np.random.default_rng(0)
    uid = generate_uid()
    paths = []
    for k in range(11):
        truth = np.where(r < 95, 1000.0, 0.0)
        if k == 0:
            d = np.hypot(yy - 81.4, xx - 81.4) * spacing
            truth = np.where(d < 11, 0.6 * truth, np.where(d < 14.5, 0.02 * truth, truth))
        px = np.hypot(truth + rng.normal(0, 10, truth.shape), rng.normal(0, 10, truth.shape))
        d = ds.copy()
        d.Rows = d.Columns = n
        d.PixelSpacing = [spacing, spacing]
        d.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        d.ImagePositionPatient = [-125.0, -125.0, 10.0 * k]
        d.PixelData = np.clip(np.rint(px), 0, 32767).astype(np.int16).tobytes()
        d.SeriesInstanceUID, d.SOPInstanceUID, d.InstanceNumber = uid, generate_uid(), k + 1
        p = folder / f"acr_{k:02d}.dcm"
        d.save_as(p)
        paths.append(p)
    return paths


def decode(paths: list[Path]) -> list[np.ndarray]:
    return [pydicom.dcmread(p).pixel_array for p in paths]


def bench(label: str, folder: Path, paths: list[Path], repeats: int) -> float:
    series = group_series(load_dicom(folder))
    images = series[0].images
    t = interleaved({
        "decode": lambda: decode(paths),
        "load": lambda: group_series(load_dicom(folder)),
        "acr": lambda: analyse_acr(images),
        "scan": lambda: analyse_scan(series, "baseline"),
        "end_to_end": lambda: analyse_scan(group_series(load_dicom(folder)), "baseline"),
    }, repeats)
    shape = images[0].pixels.shape
    print(f"{label}: {len(images)} slices {shape[0]}x{shape[1]} from {len(paths)} file(s)")
    print(f"  {'decode only (dcmread + pixel_array)':44s} {t['decode'].min() * 1e3:8.1f} ms")
    for key, what in (("load", "load_dicom + group_series (edge)"), ("acr", "analyse_acr (hazen's 4 ACR tasks)"),
                      ("scan", "analyse_scan (ACR path, M2/M3 figures)"), ("end_to_end", "end to end (load + analyse)")):
        ratio = float(np.median(t[key] / t["decode"]))
        print(f"  {what:44s} {t[key].min() * 1e3:8.1f} ms   ratio to decode {ratio:6.2f}")
    return float(t["end_to_end"].min())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"OpenCV {'present' if HAVE_CV2 else 'ABSENT (numpy centres)'}; {args.repeats} interleaved rounds: "
          "best time, median ratio")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        cases = []
        if ACR.is_dir():
            for name in ("Siemens", "Siemens_Sola_1.5T_T2", "GE"):
                folder = ACR / name
                cases.append((f"shared {name}", folder, sorted(p for p in folder.iterdir() if p.is_file())))
        else:
            folder = Path(tmp)
            cases.append(("synthetic ACR series", folder, synthetic_series(folder)))
        for label, folder, paths in cases:
            worst = max(worst, bench(label, folder, paths, args.repeats))
    first = cases[0][0]
    print(f"target: an 11-slice ACR series analysed end to end in < {TARGET_S:g} s; slowest case {worst:.2f} s "
          f"({'met' if worst < TARGET_S else 'NOT met'}; first case {first})")
    h.emit("ACR series analysed end to end (slowest case)", f"< {TARGET_S:g} s", f"{worst:.2f} s ({len(cases)} cases)",
           h.verdict(worst, "<", TARGET_S), level="kernel")
    print(f"peak RSS {peak_rss_mib():.0f} MiB")


if __name__ == "__main__":
    main()
