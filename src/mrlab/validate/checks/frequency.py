"""Frequency response of the angulation axes (A6) from a chirp: Welch transfer function
slave/master with coherence, a single-pole-plus-delay fit, -3 dB bandwidth and delay.
Inconclusive when the coherence in the band is too low to trust the estimate."""

from __future__ import annotations

import numpy as np

from mrlab.validate.analysis import TransferEstimate, align, bandwidth_3db, fit_fopdt, transfer_function, uniform_rate_hz
from mrlab.validate.checks.base import CheckDef, Context, pick_axis


def frequency_response(
    ctx: Context, t: np.ndarray, x: np.ndarray, y: np.ndarray, *, band_key: str = "band_hz"
) -> tuple[TransferEstimate | None, dict]:
    """Welch TF y/x and its FOPDT fit in the spec group's band; emits the coherence,
    bandwidth and delay verdicts. Returns the estimate and the details it reported."""
    win = (float(t[0]), float(t[-1]))
    names = ["coherence", "bandwidth", "delay"]
    f_lo, f_hi = (float(v) for v in ctx.param(band_key))
    seg = float(ctx.param("segment_s"))
    if t[-1] - t[0] < 2 * seg:
        ctx.inconclusive_all(f"run lasts {t[-1] - t[0]:.3g} s; the {seg:g} s Welch segments need at least twice that", win, names=names)
        return None, {}
    fs = uniform_rate_hz(t)
    te = transfer_function(x, y, fs, segment_s=seg)
    band = te.band(f_lo, f_hi)
    if np.count_nonzero(band) < 4:
        ctx.inconclusive_all(f"fewer than 4 frequency bins in {f_lo}-{f_hi} Hz with {seg:g} s segments", win, names=names)
        return te, {}
    coh = te.coherence[band]
    mean_coh = float(np.mean(coh))
    det: dict = {"band_hz": [f_lo, f_hi], "segment_s": seg, "n_bins": int(band.sum()),
                 "coherence_min": float(coh.min()), "coherence_mean": mean_coh}
    ctx.judge("coherence", mean_coh, win, details=det)
    if mean_coh < ctx.param("min_coherence"):
        reason = f"coherence {mean_coh:.2f} in {f_lo}-{f_hi} Hz below {ctx.param('min_coherence')}: no trustworthy response"
        ctx.inconclusive("bandwidth", reason, win, details=det)
        ctx.inconclusive("delay", reason, win, details=det)
        return te, det
    fit = fit_fopdt(te.freq_hz[band], te.h[band], weights=coh)
    mag = np.abs(te.h[band])
    det.update({"fit_gain": fit.gain, "fit_pole_hz": fit.pole_hz, "fit_delay_s": fit.delay_s,
                "fit_rms_error": fit.rms_error,
                "empirical_bandwidth_hz": bandwidth_3db(te.freq_hz[band], mag, reference=fit.gain)})
    ctx.judge("bandwidth", fit.pole_hz, win, details=det)
    ctx.judge("delay", fit.delay_s, win, details=det)
    return te, det


def check_frequency_response(ctx: Context) -> None:
    axis = pick_axis(ctx)
    if axis is None:
        ctx.inconclusive_all("missing signals: master_q1/master_q2")
        return
    if not ctx.require(f"master_{axis}", f"slave_{axis}"):
        return
    t, m, s = align(*ctx.sig(f"master_{axis}"), *ctx.sig(f"slave_{axis}"))
    frequency_response(ctx, t, m, s)


CHECK = CheckDef(
    check_frequency_response,
    frozenset({"coherence", "bandwidth", "delay"}),
    needs=("master_q1|master_q2", "slave_q1|slave_q2"),
    params=("band_hz", "segment_s", "min_coherence"),
)
