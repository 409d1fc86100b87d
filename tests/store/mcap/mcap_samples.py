"""Sample frames with known values for the MCAP tests."""

from __future__ import annotations

import numpy as np

from mrlab.signals import TopicFrame

T0_NS = 1_700_000_000_000_000_000  # a Unix-epoch base, as real logs have


def ramp_frames(n: int, period_ns: int = 1_000_000, t0_ns: int = T0_NS) -> dict[str, TopicFrame]:
    """Known values: sample i of field k is i + k/10 (slave), -i (lines): exact in float64."""
    t = t0_ns + np.arange(n, dtype=np.int64) * period_ns
    i = np.arange(n, dtype=np.float64)
    return {
        "/slave/actuators": TopicFrame(t, {"q1_m": i, "q2_m": i + 0.1, "z_m": i + 0.2}),
        "/lines/pressure": TopicFrame(t, {"line1_pa": -i, "line2_pa": -i - 1, "line3_pa": -i - 2}),
    }
