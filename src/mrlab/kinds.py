"""Experiment kinds: the shared vocabulary of ingest, simulator protocols, validation and
dashboards. A kind names the protocol a run followed, and so which checks apply and which
dashboard shows it. The run metadata fields are defined in `mrlab.runmeta`."""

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

# Robot configurations of an mr_scan run: the no-robot baseline and three with the robot
SCAN_CONFIGURATIONS: tuple[str, ...] = ("baseline", "bedside", "in_bore", "actuating")


def check_kind(kind: str) -> str:
    """`kind` if known, else ValueError listing the known kinds."""
    if kind not in KINDS:
        raise ValueError(f"unknown experiment kind {kind!r}; known: {', '.join(KINDS)}")
    return kind
