"""Signal-analysis primitives shared by the spec checks and the simulator's calibration
tests: pure functions on numpy arrays, SI units, no I/O.

- timebase: `clock_stats`, `align`, `uniform_rate_hz`, `true_runs`, `rising_edges`
- steps: `detect_plateaus`, `segment_staircase`, `settled_mean`, `speed`
- fit: `line_fit`, `pearson_r`, `error_stats`
- lag: `xcorr_lag`
- spectral: `transfer_function`, `fit_fopdt`, `fopdt_response`, `bandwidth_3db`
- quality: `nonfinite_fraction`, `saturation`
"""

from mrlab.validate.analysis.fit import ErrorStats, LineFit, error_stats, line_fit, pearson_r
from mrlab.validate.analysis.lag import Lag, xcorr_lag
from mrlab.validate.analysis.quality import Saturation, nonfinite_fraction, saturation
from mrlab.validate.analysis.spectral import (
    FopdtFit,
    TransferEstimate,
    bandwidth_3db,
    fit_fopdt,
    fopdt_response,
    transfer_function,
)
from mrlab.validate.analysis.steps import (
    Plateau,
    Run,
    Staircase,
    Step,
    detect_plateaus,
    merge_plateaus,
    moving_average,
    segment_staircase,
    settled_mean,
    speed,
    steps_between,
)
from mrlab.validate.analysis.timebase import (
    ClockStats,
    align,
    clock_stats,
    rising_edges,
    true_runs,
    uniform_rate_hz,
    window_mask,
)

__all__ = [
    "ClockStats", "ErrorStats", "FopdtFit", "Lag", "LineFit", "Plateau", "Run", "Saturation",
    "Staircase", "Step", "TransferEstimate", "align", "bandwidth_3db", "clock_stats",
    "detect_plateaus", "error_stats", "fit_fopdt", "fopdt_response", "line_fit", "merge_plateaus",
    "moving_average", "nonfinite_fraction", "pearson_r", "rising_edges", "saturation",
    "segment_staircase", "settled_mean", "speed", "steps_between", "transfer_function",
    "true_runs", "uniform_rate_hz", "window_mask", "xcorr_lag",
]
