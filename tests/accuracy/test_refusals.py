"""Nonsense logs are refused for the right reason: the gate that should catch each one
says so (inconclusive with that reason), never a pass, never a silent number."""

from __future__ import annotations

import pytest

from mrlab.accuracy import all_cases, evaluate
from mrlab.validate import load_spec

WHY = {  # case -> (check id, status, words the reason must contain)
    "staircase-as-chirp": ("frequency_response.bandwidth", "inconclusive", "not a sweep"),
    "steps-as-chirp": ("frequency_response.delay", "inconclusive", "not a sweep"),
    "noise-as-chirp": ("frequency_response.bandwidth", "inconclusive", "above its noise"),
    "flat-as-chirp": ("frequency_response.bandwidth", "inconclusive", "does not move"),
    "sine-as-chirp": ("frequency_response.bandwidth", "inconclusive", "a tone"),
    "disconnected-slave-chirp": ("frequency_response.bandwidth", "inconclusive", "coherence"),
    "noise-as-trapezoid": ("dynamic_tracking.rms_error", "inconclusive", "above its noise"),
    "dead-pressure-sensor-staircase": ("motion_transmission.holding_force", "inconclusive", "does not respond"),
    "flat-as-insertion-force": ("insertion_force.transparency_push", "inconclusive", "does not sweep"),
    "disconnected-needle-insertion-force": ("insertion_force.transparency_pull", "inconclusive", "does not follow"),
    "disconnected-slave-insertion-steps": ("insertion_motion.motion_ratio", "inconclusive", "does not follow"),
}
CASES = {c.name: c for c in all_cases() if c.name in WHY}


@pytest.mark.parametrize("name", sorted(WHY))
def test_refused_by_the_right_gate(name):
    out = evaluate(CASES[name], load_spec())
    cid, status, words = WHY[name]
    v = out.verdicts[cid]
    assert v.status == status and words in v.reason, (v.status, v.reason)
