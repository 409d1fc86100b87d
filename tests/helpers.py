"""Synthetic bench logs for tests: a 1 kHz staircase-like CSV with known values."""

from __future__ import annotations

import numpy as np
import pandas as pd

COLUMNS_SI = {
    "master_q1_mm": ("master_q1", 1e-3),
    "slave_q1_mm": ("slave_q1", 1e-3),
    "line1_psi": ("line1", 6894.757293168361),
    "needle_force_N": ("needle_force", 1.0),
}


def bench_frame(n: int = 2000, rate_hz: float = 1000.0, seed: int = 0) -> pd.DataFrame:
    """A DataFrame with t_s and a few channels in rig units (mm, psi, N)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    master = 20.0 * np.sin(2 * np.pi * 0.5 * t)
    return pd.DataFrame({
        "t_s": t,
        "master_q1_mm": master,
        "slave_q1_mm": 0.95 * master + rng.normal(0, 0.01, n),
        "line1_psi": 2.0 + rng.normal(0, 0.1, n),
        "needle_force_N": rng.normal(0.5, 0.05, n),
    })


def bench_csv(n: int = 2000, **kw) -> bytes:
    return bench_frame(n, **kw).to_csv(index=False).encode()
