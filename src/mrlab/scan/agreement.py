"""docs/accuracy-mr.md: how closely mrlab's MR figures agree with hazen 2.0.0 on every shared
data set, with and without OpenCV, and how accurate they are on generated phantoms.

Run: python -m mrlab.scan.agreement [--data ../shared/data] [--out docs/accuracy-mr.md]
(reads the shared DICOM folders and hazen's recorded results; writes markdown).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
import pydicom

import mrlab.scan.hazen_centre as hc
from mrlab.scan import analyse_scan, group_series, load_dicom
from mrlab.scan.acr.analysis import analyse_acr, analyse_localiser
from mrlab.scan.acr.synth import SPACING_MM, acr_series, rice_mean
from mrlab.scan.acr.uniformity import roi_radius_px

ACR_AXIAL = ("Siemens", "Siemens2", "GE", "PhilipsAchieva", "Siemens_Aera_1.5T_T1", "GE_Signa_3T_T1",
             "SiemensSolaFit", "Siemens_Sola_1.5T_T2")
ACR_LOCALISERS = ("SiemensSolaFitLocalizer", "GE_Signa_1.5T_Sagittal_Localizer")
COMMAND = "python -m mrlab.scan.agreement"
_T = TypeVar("_T")


def _need(value: _T | None, what: str) -> _T:
    """`value`, or an error naming the figure that was not measured (every table cell needs one)."""
    if value is None:
        raise RuntimeError(f"{what} was not measured")
    return value


def _pct(ours: float | None, theirs: float | None) -> str:
    if theirs is None or ours is None or not math.isfinite(ours):
        return "-"
    return f"{100 * (ours / theirs - 1):+.3f} %" if theirs else f"{ours - theirs:+.3g}"


def snr_rows(data: Path) -> list[list[str]]:
    """Every SNR figure of the MagNET pairs (mr_snr, mr_snr/batch_guess) vs hazen."""
    rows = []
    root = data / "mr_snr"
    base = json.loads((root / "hazen_results.json").read_text())["results"]
    batch = json.loads((root / "hazen_batch_guess_results.json").read_text())["pairs"]
    sets = [(k, [root / f for f in v["files"]], v["summary"]["subtraction_measured"],
             list(v["summary"]["smoothing_measured"].values())) for k, v in base.items()]
    sets += [(k, [root / f for f in v["files"]], v["hazen_2_0_0"]["snr_subtraction_measured"],
              [v["hazen_2_0_0"]["snr_smoothing_measured"][a] for a in ("ACQ1", "ACQ2")]) for k, v in batch.items()]
    for name, files, sub, smooth in sets:
        a = analyse_scan(group_series([im for f in files for im in load_dicom(f)]), "baseline")
        ours = _need(a.pairs[0].subtraction, f"{name}: subtraction SNR").snr
        rows.append([name, "pair", "subtraction", f"{sub:.2f}", f"{ours:.2f}", _pct(ours, sub)])
        for k, (q, h) in enumerate(zip(a.images, smooth), 1):
            smoothed = _need(q.smoothed, f"{name} image {k}: smoothed SNR").snr
            rows.append([name, f"image {k}", "smoothed (9 px)", f"{h:.2f}", f"{smoothed:.2f}", _pct(smoothed, h)])
    return rows


def acr_rows(data: Path) -> list[list[str]]:
    """Per ACR folder: largest length difference and the other figures' differences."""
    root = data / "mr_acr"
    ref = json.loads((root / "hazen_acr_results.json").read_text())["folders"]
    second = group_series(load_dicom(root / "Siemens2"))[0].images
    rows = []
    for name in ACR_AXIAL:
        r = ref[name]
        h = dict(r.get("hazen_2_0_0_cli") or r["hazen_2_0_0_outputs"])
        piu_h = h.get("uniformity_piu_percent", h.get("acr_uniformity_percent"))
        psg_h = h.get("ghosting_psg_percent", h.get("acr_ghosting_percent"))
        [s] = group_series(load_dicom(root / name))
        a = analyse_acr(s.images, second if name == "Siemens" else None)
        g = _need(a.geometry, f"{name}: geometric accuracy")
        ours = [v * 1e3 for v in g.slice1.values_m() + g.slice5.values_m()]
        theirs = h["geometric_accuracy_slice1_mm"] + h["geometric_accuracy_slice5_mm"]
        dl = max(abs(x - y) for x, y in zip(ours, theirs))
        dd = max(abs(g.distortion.mean_error_m * 1e3 - h["distortion_mean_error_mm"]),
                 abs(g.distortion.max_abs_error_m * 1e3 - h["distortion_max_abs_error_mm"]))
        sub = "-"
        snr = _need(a.snr, f"{name}: ACR SNR")
        if snr.pair:
            sub = _pct(_need(snr.pair.subtraction, f"{name}: subtraction SNR").snr,
                       h["acr_snr_subtraction_measured_vs_Siemens2"])
        psg = "hazen NaN; refused" if psg_h is None and a.ghosting is None else (
            f"{a.ghosting.psg_pct - _need(psg_h, f'{name}: hazen PSG'):+.4f} pp" if a.ghosting else "-")
        piu = _need(a.uniformity, f"{name}: uniformity").piu_pct
        rows.append([name, f"{dl:.3f}", f"{dd:.3f}", f"{abs(g.distortion.cov_pct - h['distortion_cov_percent']):.3f}",
                     _pct(_need(snr.smoothed, f"{name}: smoothed SNR").snr, h["acr_snr_smoothing_measured"]), sub,
                     f"{piu - _need(piu_h, f'{name}: hazen PIU'):+.4f} pp", psg])
    return rows


def localiser_rows(data: Path) -> list[list[str]]:
    """hazen's sagittal localiser length vs mrlab's."""
    root = data / "mr_acr"
    ref = json.loads((root / "hazen_acr_results.json").read_text())["folders"]
    rows = []
    for name in ACR_LOCALISERS:
        [im] = load_dicom(root / name)
        ours = _need(analyse_localiser(im).sagittal, f"{name}: sagittal length").length_m * 1e3
        h = ref[name]["hazen_2_0_0_cli"]["sagittal_length_mm"]
        rows.append([name, f"{h:.2f}", f"{ref[name]['expected_from_hazen_tests']['sagittal_length_mm']:.2f}",
                     f"{ours:.2f}", f"{ours - h:+.3f}"])
    return rows


def without_opencv(fn: Callable[[], list[list[str]]]) -> list[list[str]]:
    """`fn` with hazen_centre.HAVE_CV2 forced off (the numpy centre estimates)."""

    saved = hc.HAVE_CV2
    hc.HAVE_CV2 = False
    try:
        return fn()
    finally:
        hc.HAVE_CV2 = saved


def synthetic_rows() -> list[list[str]]:
    """Known truth: bias and spread of each ACR figure over the generated grid per SNR."""


    errs: dict[tuple[float, str], list[float]] = {}
    for sigma, diam, off in itertools.product((5.0, 10.0, 20.0, 50.0), ((190.0, 190.0), (186.0, 194.0), (193.8, 190.0)),
                                              ((0.0, 0.0), (7.3, -4.6), (-12.0, 9.5))):
        a = analyse_acr(acr_series(sigma=sigma, diameter_mm=diam, offset_px=off, gradient=0.04, ghost_level=0.03,
                                   seed=int(10 * sigma + diam[0])).images)
        radius = diam[0] / 2 / SPACING_MM
        inner = roi_radius_px(200, SPACING_MM) - roi_radius_px(1, SPACING_MM)
        t_psg = 100 * (rice_mean(30.0, sigma) - rice_mean(0.0, sigma)) / 1000
        e = errs.setdefault
        g = _need(a.geometry, "generated series: geometric accuracy")
        for m, d in zip((g.slice1.horizontal_m, g.slice1.vertical_m), diam):
            e((sigma, "length (mm)"), []).append(m * 1e3 - d)
        smoothed = _need(_need(a.snr, "generated series: ACR SNR").smoothed, "generated series: smoothed SNR")
        e((sigma, "smoothed SNR (%)"), []).append(100 * (smoothed.snr * sigma / 1000 - 1))
        e((sigma, "PIU (pp)"), []).append(_need(a.uniformity, "generated series: uniformity").piu_pct
                                          - 100 * (1 - 0.04 * inner / radius))
        e((sigma, "PSG (% of truth)"), []).append(100 * (_need(a.ghosting, "generated series: ghosting").psg_pct
                                                          / t_psg - 1))
    rows = []
    for (sigma, metric), v in sorted(errs.items(), key=lambda kv: (kv[0][1], -kv[0][0])):
        x = np.asarray(v)
        rows.append([metric, f"{1000 / sigma:g}", str(x.size), f"{x.mean():+.3f}", f"{x.std(ddof=1):.3f}",
                     f"{np.abs(x).max():.3f}"])
    return rows


def rescale_rows(data: Path) -> list[list[str]]:
    """The Siemens MagNET pair rewritten with Philips-style rescale tags (slope 2.4679,
    intercept -5053): SNR on stored values (the checks') and on rescaled values."""


    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in sorted((data / "mr_snr" / "Siemens").iterdir()):
            ds = pydicom.dcmread(f)
            ds.RescaleSlope, ds.RescaleIntercept = 2.4679, -5053.0
            ds.save_as(Path(tmp) / f.name)
        plain = analyse_scan(group_series(load_dicom(data / "mr_snr" / "Siemens")), "baseline")
        a = analyse_scan(group_series(load_dicom(Path(tmp))), "baseline")
    for what, ours, ref, resc in [("pair, subtraction", a.pairs[0].subtraction, plain.pairs[0].subtraction,
                                   a.pairs[0].subtraction_rescaled)] + [
            (f"image {k}, smoothed", q.smoothed, p.smoothed, q.smoothed_rescaled)
            for k, (q, p) in enumerate(zip(a.images, plain.images), 1)]:
        o, r, rs = (_need(x, f"{what}: {how}") for x, how in ((ours, "SNR"), (ref, "SNR without rescale tags"),
                                                               (resc, "rescaled SNR")))
        rows.append([what, f"{r.snr:.2f}", f"{o.snr:.2f}", f"{rs.snr:.2f}", _pct(rs.snr, o.snr)])
    return rows


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


def render(data: Path) -> str:
    snr_h = ["data set", "what", "method", "hazen 2.0.0", "mrlab", "difference"]
    acr_h = ["series", "max abs length diff (mm)", "max abs distortion diff (mm)", "CoV diff (pp)",
             "smoothed SNR diff", "subtraction SNR diff", "PIU diff", "PSG diff"]
    lines = ["# MR image quality: agreement with hazen and accuracy on known truth", "",
             f"Generated by `{COMMAND}`; do not edit by hand. Reference: hazen 2.0.0's own results stored beside",
             "the shared data (`../shared/data/mr_snr`, `../shared/data/mr_acr`). Pixel values are the stored ones,",
             "as hazen reads them; tolerances held by the tests: SNR 1 % (MagNET pairs), ACR lengths 0.5 mm, the",
             "other ACR figures 2 %. Differences of a few thousandths of a percent are hazen's 2-decimal rounding.",
             "", "## MR", "", "### SNR of the MagNET pairs (raw SNR; normalised = raw x the same factor)",
             ""]
    lines += table(snr_h, snr_rows(data))
    lines += ["", "### ACR series (hazen's four axial tasks; pp = percentage points)", ""]
    lines += table(acr_h, acr_rows(data))
    lines += ["", "The sagittal localisers are refused by the axial tasks (they need the 11-slice axial series), with",
              "that reason, and measured as hazen's separate sagittal task measures them:", ""]
    lines += table(["localiser", "hazen 2.0.0 (mm)", "hazen's test (mm, +-0.5)", "mrlab (mm)", "difference (mm)"],
                   localiser_rows(data))
    lines += ["",
              "### Without OpenCV (numpy centre estimates)", "",
              "hazen's phantom centres come from OpenCV (shape detection, Hough circles); without it mrlab estimates",
              "them with numpy and says so in its notes. The same comparisons then:", ""]
    lines += table(snr_h, without_opencv(lambda: snr_rows(data)))
    lines += [""] + table(acr_h, without_opencv(lambda: acr_rows(data)))
    lines += ["", "The sagittal localiser length needs OpenCV (hazen's rectangle detection); without it the localiser",
              "is refused with that reason."]
    lines += ["", "### Known truth: generated ACR series", "",
              "Eleven 256x256 slices of a disc (diameters 186-194 mm, offsets up to 12 px), Rician noise, a 4 % signal",
              "gradient and a 3 % ghost above and below the phantom on slice 7 (`mrlab.scan.acr.synth`). Error =",
              "measured - truth; lengths are hazen's whole-pixel ones (1 px = 0.98 mm). At SNR 20 noise above hazen's",
              "7 % mask threshold joins the mask and the lengths grow: hazen's method, reproduced.", ""]
    lines += table(["figure", "SNR", "n", "bias", "spread", "max abs"], synthetic_rows())
    lines += ["", "### Stored and rescaled pixel values", "",
              "The Siemens pair rewritten with a Philips-style modality rescale (slope 2.4679, intercept -5053): SNR on",
              "the stored values does not move (hazen's, and what the M checks use); on rescaled values the intercept",
              "shifts the signal and not the noise, the drop the issue saw on a Philips pair (here the mean turns",
              "negative: this pair's stored signal, ~1500, is below intercept / slope = 2048). Both are reported.", ""]
    lines += table(["figure", "no rescale tags", "stored values", "rescaled values", "rescaled vs stored"],
                   rescale_rows(data))
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    root = Path(__file__).resolve().parents[3]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=root / ".." / "shared" / "data")
    ap.add_argument("--out", type=Path, default=root / "docs" / "accuracy-mr.md")
    args = ap.parse_args(argv)
    args.out.write_text(render(args.data))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
