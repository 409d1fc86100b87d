"""Frequency response of the angulation axes (A6) from a chirp: bandwidth and delay from a
time-domain first-order-plus-delay fit of slave on master (`analysis.fopdt`, unbiased on
a single sweep), over the band the master actually excites (measured from its own
spectrum); coherence from Welch spectra in that band.

Validity gates, each making the verdicts inconclusive with its reason: the input must
move above its noise, must not hold still for most of the run (steps or a staircase are
not a sweep), must sweep at least an octave, the coherence must reach the spec's
minimum, and the fit must explain the output (variance accounted for), sit inside its
search bounds, have positive gain and non-negative delay, and resolve the pole and the
delay (2-sigma uncertainty, robust to model mismatch; the interval is in the details,
the spec's tolerance stays the measurement allowance)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mrlab.validate.analysis import align, transfer_function, uniform_rate_hz
from mrlab.validate.analysis.excitation import active_span, excitation
from mrlab.validate.analysis.fopdt import TimeFit, block_mean, fit_fopdt_time
from mrlab.validate.checks.base import CheckDef, Context, pick_axis

# Gate defaults; a spec group may override any of them by a parameter of the same name.
GATES: dict[str, float] = {
    "min_input_snr": 20.0,  # input peak-to-peak / its white-noise sigma
    "max_still_fraction": 0.5,  # share of the run the input holds within 5 % of its range over 0.5 s
    "min_octaves": 1.0,  # width of the band holding 95 % of the input's energy
    "min_vaf": 0.9,  # variance of the output the fit accounts for
    "max_lead_s": 0.01,  # a fitted delay below -max_lead_s: the output leads the input
    "max_pole_rel_unc": 0.5,  # 2-sigma relative uncertainty of the pole: beyond it, not resolved
    "max_delay_unc_s": 0.05,  # 2-sigma uncertainty of the delay: beyond it, not resolved
}
NAMES = ["coherence", "bandwidth", "delay"]


def gate(ctx: Context, key: str) -> float:
    """A gate threshold: the spec group's parameter if it has one, else the default."""
    return float(ctx.group.params.get(key, GATES[key]))


def input_gates(ctx: Context, x: np.ndarray, fs: float, what: str) -> tuple[Any, str]:
    """(excitation, reason): reason is non-empty when `x` is not a sweep to identify from."""
    exc = excitation(x, fs)
    noise = exc.noise_sigma if np.isfinite(exc.noise_sigma) else 0.0
    if exc.range == 0 or exc.range < gate(ctx, "min_input_snr") * noise:
        return exc, (f"{what} does not move above its noise: peak-to-peak {exc.range:.3g} vs noise sigma "
                     f"{noise:.3g} (need {gate(ctx, 'min_input_snr'):g}x)")
    if exc.still_fraction > gate(ctx, "max_still_fraction"):
        return exc, (f"{what} is not a sweep: it holds still for {exc.still_fraction:.0%} of the run "
                     f"(steps or a staircase)")
    if exc.octaves < gate(ctx, "min_octaves"):
        return exc, (f"{what} excites only {exc.f_lo_hz:.3g}-{exc.f_hi_hz:.3g} Hz ({exc.octaves:.2f} octaves, need "
                     f"{gate(ctx, 'min_octaves'):g}): a tone, not a sweep")
    return exc, ""


def fit_gates(ctx: Context, fit: TimeFit) -> dict[str, str]:
    """Reasons, per verdict name, the fit cannot be trusted (empty when it can)."""
    both = ""
    if fit.at_bound:
        both = f"the fit sits at its search bound on {', '.join(fit.at_bound)}: no response of this model"
    elif fit.vaf < gate(ctx, "min_vaf"):
        both = (f"the fit explains only {fit.vaf:.0%} of the output variance (need {gate(ctx, 'min_vaf'):.0%}): "
                "the output does not follow the input through a lag and a delay")
    elif fit.gain <= 0:
        both = f"fitted gain {fit.gain:.3g} <= 0: the output moves against the input (sign or wiring?)"
    elif fit.delay_s < -gate(ctx, "max_lead_s"):
        both = f"fitted delay {fit.delay_s * 1e3:.1f} ms < 0: the output leads the input (columns swapped?)"
    if both:
        return {"bandwidth": both, "delay": both}
    out = {}
    if 2 * fit.pole_rel_se > gate(ctx, "max_pole_rel_unc"):
        out["bandwidth"] = (f"pole {fit.pole_hz:.3g} Hz not resolved by the excited band: 2-sigma uncertainty "
                            f"{2 * fit.pole_rel_se:.0%} (limit {gate(ctx, 'max_pole_rel_unc'):.0%})")
    if 2 * fit.delay_se_s > gate(ctx, "max_delay_unc_s"):
        out["delay"] = (f"delay not resolved: 2-sigma uncertainty {2 * fit.delay_se_s * 1e3:.1f} ms "
                        f"(limit {gate(ctx, 'max_delay_unc_s') * 1e3:g} ms)")
    return out


def frequency_response(
    ctx: Context, t: np.ndarray, x: np.ndarray, y: np.ndarray, *, band_key: str = "band_hz", what: str = "input"
) -> dict[str, object]:
    """Coherence, bandwidth and delay verdicts of y against input x (one uniform time
    base). Returns the details it reported."""
    fs = uniform_rate_hz(t)
    # only the span where the input moves: elsewhere the output answers other sources
    i0, i1 = active_span(x, fs)
    t, x, y = t[i0:i1], x[i0:i1], y[i0:i1]
    win = (float(t[0]), float(t[-1]))
    # block means (one linear filter on both signals: their relation is unchanged) to
    # ~250 Hz for the input's spectrum, then to ~50 x its band's top for coherence and fit
    q0 = max(1, int(fs // 250))
    exc, why = input_gates(ctx, block_mean(x, q0), fs / q0, what)
    protocol_band_hz = [float(v) for v in ctx.param(band_key)]
    det: dict[str, object] = {"protocol_band_hz": protocol_band_hz,
                 "excited_band_hz": [exc.f_lo_hz, exc.f_hi_hz], "input_still_fraction": exc.still_fraction,
                 "input_range": exc.range, "input_noise_sigma": exc.noise_sigma, "active_span_s": list(win)}
    if why:
        ctx.inconclusive_all(why, win, names=NAMES)
        return det
    q = max(1, int(fs // (50 * exc.f_hi_hz)))
    x, y, fs = block_mean(x, q), block_mean(y, q), fs / q
    seg = float(ctx.param("segment_s"))
    if t[-1] - t[0] < 2 * seg:
        ctx.inconclusive_all(f"run lasts {t[-1] - t[0]:.3g} s; the {seg:g} s Welch segments of the coherence need "
                             "at least twice that", win, names=NAMES)
        return det
    te = transfer_function(x, y, fs, segment_s=seg)
    # coherence where the input excites and the protocol states its figure; the whole
    # excited band when a sweep lies outside the protocol's band
    p_lo, p_hi = protocol_band_hz
    c_lo, c_hi = max(exc.f_lo_hz, p_lo), min(exc.f_hi_hz, p_hi)
    band = te.band(c_lo, c_hi)
    if np.count_nonzero(band) < 4:
        c_lo, c_hi = exc.f_lo_hz, exc.f_hi_hz
        band = te.band(c_lo, c_hi)
    if np.count_nonzero(band) < 4:
        ctx.inconclusive_all(f"fewer than 4 frequency bins of {seg:g} s segments in the excited band "
                             f"{exc.f_lo_hz:.3g}-{exc.f_hi_hz:.3g} Hz", win, names=NAMES)
        return det
    coh = te.coherence[band]
    mean_coh = float(np.mean(coh))
    det.update({"segment_s": seg, "coherence_band_hz": [c_lo, c_hi], "n_bins": int(band.sum()),
                "coherence_min": float(coh.min()), "coherence_mean": mean_coh})
    ctx.judge("coherence", mean_coh, win, details=det)
    if mean_coh < ctx.param("min_coherence"):
        reason = (f"coherence {mean_coh:.2f} in {c_lo:.3g}-{c_hi:.3g} Hz below "
                  f"{ctx.param('min_coherence')}: no trustworthy response")
        ctx.inconclusive("bandwidth", reason, win, details=det)
        ctx.inconclusive("delay", reason, win, details=det)
        return det
    fit = fit_fopdt_time(x, y, fs, f_lo_hz=exc.f_lo_hz, f_hi_hz=exc.f_hi_hz)
    det.update({"fit_gain": fit.gain, "fit_pole_hz": fit.pole_hz, "fit_delay_s": fit.delay_s,
                "fit_vaf": fit.vaf, "fit_rms_residual": fit.rms_residual, "fit_pole_rel_se": fit.pole_rel_se,
                "fit_delay_se_s": fit.delay_se_s, "fit_rate_hz": fit.rate_hz, "method": "time-domain FOPDT fit"})
    bad = fit_gates(ctx, fit)
    ranges = {"bandwidth": (fit.pole_hz * np.exp(-2 * fit.pole_rel_se), fit.pole_hz * np.exp(2 * fit.pole_rel_se)),
              "delay": (fit.delay_s - 2 * fit.delay_se_s, fit.delay_s + 2 * fit.delay_se_s)}
    for name, value in (("bandwidth", fit.pole_hz), ("delay", fit.delay_s)):
        lo, hi = ranges[name]
        if name in bad:
            ctx.inconclusive(name, bad[name], win, value=value, details={**det, f"{name}_2sigma": [lo, hi]})
        else:
            ctx.judge(name, value, win, details={**det, f"{name}_2sigma": [lo, hi]})
    return det


def check_frequency_response(ctx: Context) -> None:
    axis = pick_axis(ctx)
    if axis is None:
        ctx.not_applicable_all(["master_q1|master_q2"])
        return
    if not ctx.require(f"master_{axis}", f"slave_{axis}"):
        return
    t, m, s = align(*ctx.sig(f"master_{axis}"), *ctx.sig(f"slave_{axis}"))
    frequency_response(ctx, t, m, s, what=f"master_{axis}")


CHECK = CheckDef(
    check_frequency_response,
    frozenset({"coherence", "bandwidth", "delay"}),
    needs=("master_q1|master_q2", "slave_q1|slave_q2"),
    params=("band_hz", "segment_s", "min_coherence"),
)
