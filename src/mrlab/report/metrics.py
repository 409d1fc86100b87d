"""The key metrics a nightly report plots per rig and watches for drift: dead zone (A2),
bandwidth and delay (A6, N2), force transparency (N3) and MR SNR change (M2), with the
display scale of each and the floor under its drift denominator."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KeyMetric:
    """A verdict (exact check_id, or a prefix ending in '.') followed over time.

    `scale` turns the SI value into `display_unit`; `floor_si` bounds the denominator of
    the relative drift from below, so a median near zero does not make noise a drift."""

    check: str
    label: str
    display_unit: str
    scale: float
    floor_si: float

    def matches(self, check_id: str) -> bool:
        return check_id.startswith(self.check) if self.check.endswith(".") else check_id == self.check


KEY_METRICS: tuple[KeyMetric, ...] = (
    KeyMetric("motion_transmission.dead_zone", "Dead zone (A2)", "mm", 1e3, 1e-4),
    KeyMetric("frequency_response.bandwidth", "Angulation bandwidth (A6)", "Hz", 1.0, 0.01),
    KeyMetric("frequency_response.delay", "Angulation delay (A6)", "ms", 1e3, 1e-3),
    KeyMetric("insertion_motion.bandwidth", "Insertion bandwidth (N2)", "Hz", 1.0, 0.01),
    KeyMetric("insertion_force.transparency_push", "Force transparency, push (N3)", "1", 1.0, 0.01),
    KeyMetric("insertion_force.transparency_pull", "Force transparency, pull (N3)", "1", 1.0, 0.01),
    KeyMetric("scan.snr_change.", "SNR change (M2)", "%", 1.0, 1.0),
)


def key_metric(check_id: str, metrics: tuple[KeyMetric, ...] = KEY_METRICS) -> KeyMetric | None:
    """The key metric a verdict belongs to, or None."""
    for m in metrics:
        if m.matches(check_id):
            return m
    return None


def matrix_column(check_id: str) -> str:
    """Matrix column of a verdict: per-topic integrity checks ('x@/topic') share one."""
    return check_id.split("@", 1)[0]
