"""Experiment kinds and run metadata keys: the shared vocabulary of ingest, simulator
protocols, validation and dashboards. A kind names the protocol a run followed, and so
which checks apply and which dashboard shows it."""

from __future__ import annotations

KINDS: dict[str, str] = {
    "staircase": "Angulation staircase, 1 mm steps each direction (A1-A4).",
    "trapezoid": "Angulation dynamic tracking, trapezoid 30 mm p-p, 5 s period (A5).",
    "chirp": "Angulation frequency response, band-limited chirp 0.1-1 Hz (A6).",
    "insertion_steps": "Needle insertion motion transmission and small steps (N1, N2, N4).",
    "insertion_force": "Needle insertion force transparency, push and pull (N3, N5).",
    "penetration": "Collaborative assisted penetration with motor oscillation (C1).",
    "virtual_fixture": "Fault-driven virtual fixture on line pressure (C2).",
    "angle_compensation": "IMU angle feedback compensation, switched on mid-run (C3, C4).",
    "mr_scan": "MR phantom scans: SNR and distortion with and without the robot (M1-M3).",
    "workspace_poses": "Static needle poses checked against the reachable workspace (K3).",
    "free": "Manual or unspecified session: only integrity and kinematic checks apply.",
}

# Run metadata keys (strings in MCAP metadata and the catalog), SI values.
META_KEYS: dict[str, str] = {
    "rig": "Rig or scanner name, e.g. 'bench-a'.",
    "kind": "Experiment kind, one of KINDS.",
    "tubing_length_m": "Water line length in m (G4: 4.6-13.7 m).",
    "fluid": "Working fluid, e.g. 'water'.",
    "operator": "Who ran it.",
    "notes": "Free text.",
    "tags": "Comma-separated tags.",
    "clock_epoch_ns": "Unix time in ns of the log's t = 0.",
    "simulated": "'true' when the simulator produced the run.",
    "protocol": "Protocol name the run followed (simulator or live session).",
    "baseline_run": "Run id of the unassisted baseline for comparisons (C1) or the no-robot scan (M2, M3).",
    "angle_feedback_on_s": "Run time (s) the angle feedback (C3) was switched on, when no ctrl_angle_feedback is logged.",
    "configuration": "Scanner runs: baseline, bedside, in_bore or actuating (M2, M3).",
}


def check_kind(kind: str) -> str:
    """`kind` if known, else ValueError listing the known kinds."""
    if kind not in KINDS:
        raise ValueError(f"unknown experiment kind {kind!r}; known: {', '.join(KINDS)}")
    return kind
