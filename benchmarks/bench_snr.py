"""Benchmark: SNR of a 256x256 pair and of a 100-slice series vs merely decoding the pixels.

Both measured in the same run (machines are noisy: compare the ratio, not absolutes).
Inputs: the shared GE MagNET pair (../shared/data/mr_snr) when present, else synthetic
DICOMs written from pydicom's MR_small header; the 100-slice series is synthesised from
the same image (fresh noise per slice) as two repeated series written to a temp folder.

Run: .venv/bin/python benchmarks/bench_snr.py [--repeats 5]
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

from mrlab.scan.dicom import load_dicom
from mrlab.scan.series import analyse_scan, group_series
from mrlab.scan.snr import snr_stack

ROOT = Path(__file__).resolve().parents[1]
GE = ROOT / ".." / "shared" / "data" / "mr_snr" / "GE"


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def interleaved(fns: dict[str, object], repeats: int) -> dict[str, np.ndarray]:
    """Run each function once per round, round after round, so that a load spike on the
    shared machine hits them alike; returns the times (s) of every round."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: np.array(v) for k, v in times.items()}


def report(label: str, t: dict[str, np.ndarray], key: str, base: str = "decode") -> str:
    """Best time, and the median over rounds of the per-round ratio to the decode time."""
    ratio = np.median(t[key] / t[base])
    return f"{label:48s} {t[key].min() * 1e3:9.2f} ms   ratio to decode {ratio:6.2f}"


def row(figure: str, t: dict[str, np.ndarray], key: str, base: str = "decode", extra: str = "") -> None:
    """A table row (no target: reported) of `key` against merely decoding the pixels, paired per round."""
    ratios = list(t[key] / t[base])
    h.emit(figure, "(reported)", f"best {t[key].min() * 1e3:.1f} ms vs decode {t[base].min() * 1e3:.1f} ms{extra}; "
           f"{np.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f}) the decode over {len(ratios)} rounds", "-",
           level="kernel", ratios=ratios)


def template() -> pydicom.Dataset:
    if GE.is_dir():
        return pydicom.dcmread(sorted(GE.iterdir())[0])
    ds = pydicom.dcmread(get_testdata_file("MR_small.dcm"))
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[:256, :256]
    disc = ((yy - 128) ** 2 + (xx - 128) ** 2 < 95 ** 2) * 1000.0
    px = np.clip(np.hypot(disc + rng.normal(0, 10, disc.shape), rng.normal(0, 10, disc.shape)), 0, 32767)
    ds.Rows = ds.Columns = 256
    ds.PixelData = px.astype(np.int16).tobytes()
    ds.ImageOrientationPatient = [0, 1, 0, 0, 0, -1]
    return ds


def write_series(ds: pydicom.Dataset, folder: Path, n: int, seed: int, series_number: int) -> list[Path]:
    rng = np.random.default_rng(seed)
    base = ds.pixel_array.astype(np.float64)
    uid = generate_uid()
    paths = []
    for k in range(n):
        px = np.clip(np.rint(base + rng.normal(0, 8, base.shape)), 0, 32767).astype(ds.pixel_array.dtype)
        d = ds.copy()
        d.PixelData = px.tobytes()
        d.SeriesInstanceUID = uid
        d.SeriesNumber = series_number
        d.SOPInstanceUID = generate_uid()
        d.InstanceNumber = k + 1
        d.ImagePositionPatient = [float(k) * 5.0, 0.0, 0.0]  # sagittal slices 5 mm apart
        p = folder / f"s{series_number}_{k:03d}.IMA"
        d.save_as(p)
        paths.append(p)
    return paths


def decode(paths: list[Path]) -> list[np.ndarray]:
    return [pydicom.dcmread(p).pixel_array for p in paths]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--slices", type=int, default=100)
    args = ap.parse_args()
    ds = template()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pair_dir = tmp / "pair"
        pair_dir.mkdir()
        if GE.is_dir():
            pair = sorted(GE.iterdir())
            source = "shared GE MagNET pair"
        else:
            pair = write_series(ds, pair_dir, 1, 1, 1) + write_series(ds, pair_dir, 1, 2, 2)
            source = "synthetic pair"
        stack_dir = tmp / "stack"
        stack_dir.mkdir()
        s1 = write_series(ds, stack_dir, args.slices, 3, 1)
        s2 = write_series(ds, stack_dir, args.slices, 4, 2)

        print(f"input: {source}, {ds.Rows}x{ds.Columns}; series: 2 x {args.slices} slices; "
              f"{args.repeats} interleaved rounds (pair), {max(1, args.repeats // 2)} (series): best time, median ratio")
        # 256x256 pair ------------------------------------------------------------------
        folder = GE if GE.is_dir() else pair_dir
        series = group_series(load_dicom(folder))
        t = interleaved({
            "decode": lambda: decode(pair),
            "load": lambda: group_series(load_dicom(folder)),
            "analyse": lambda: analyse_scan(series, "baseline"),
            "end_to_end": lambda: analyse_scan(group_series(load_dicom(folder)), "baseline"),
        }, args.repeats)
        print(f"{'pair   decode only (dcmread + pixel_array)':48s} {t['decode'].min() * 1e3:9.2f} ms")
        print(report("pair   load_dicom + group_series (edge)", t, "load"))
        print(report("pair   analyse_scan (3 SNR methods + geometry)", t, "analyse"))
        print(report("pair   end to end (load + analyse)", t, "end_to_end"))
        row(f"SNR of a {ds.Rows}x{ds.Columns} pair end to end (load + analyse_scan) / decoding it ({source})", t,
            "end_to_end")
        # 100-slice series ---------------------------------------------------------------
        n = 2 * args.slices
        stacks = [np.stack(decode(s1)), np.stack(decode(s2))]
        rounds = max(1, args.repeats // 2)
        t = interleaved({
            "decode": lambda: decode(s1 + s2),
            "snr": lambda: snr_stack(stacks[0], stacks[1], "rectangle"),
            "load": lambda: group_series(load_dicom(stack_dir)),
        }, rounds)
        res = snr_stack(stacks[0], stacks[1], "rectangle")
        row(f"snr_stack of 2 x {args.slices} slices x 3 methods / decoding the {n} files", t, "snr",
            extra=f", {t['snr'].min() / args.slices * 1e3:.2f} ms/slice")
        row(f"load_dicom + group_series of {n} files / decoding them", t, "load")
        print(f"{f'series decode only, {n} files':48s} {t['decode'].min() * 1e3:9.1f} ms "
              f"({t['decode'].min() / n * 1e3:.2f} ms/file)")
        print(report(f"series load_dicom + group_series, {n} files", t, "load"))
        print(report(f"series snr_stack, {args.slices} slices x 3 methods", t, "snr")
              + f"   ({t['snr'].min() / args.slices * 1e3:.2f} ms/slice)")
        print(f"series SNR mean over slices: subtraction {np.nanmean(res.subtraction):.1f}, "
              f"smoothed {np.nanmean(res.smoothed_subtraction):.1f}, single {np.nanmean(res.single_image):.1f}; "
              f"slices without phantom: {len(res.notes)}")
    print(f"peak RSS {peak_rss_mib():.0f} MiB")


if __name__ == "__main__":
    main()
