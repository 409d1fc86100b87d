"""Foxglove message codecs for run files: events as `foxglove.Log` (and back), the robot
as `foxglove.FrameTransforms` and `foxglove.SceneUpdate` from the forward kinematics.
Messages are built with the registry's classes (schemas from foxglove-schemas-protobuf).

An event is {kind, severity, text, duration_s, source}: `Log.name` = "<source>/<kind>",
`Log.message` = the text, with an extent appended as " (for <s> s)", `Log.level` from the
severity; `event_from_log` inverts it (old files carry `mrlab.Event`, read as they are)."""

from __future__ import annotations

import re

import numpy as np

from mrlab.schemas import registry

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "warn": 3, "error": 4, "fatal": 5}
_SEVERITY = {1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}
_EXTENT = re.compile(r" \(for ([0-9.eE+-]+) s\)$")

WORLD_FRAME = "world"  # the kinematics world: x along the bed, z up (m)
PIVOT_FRAME = "pivot"  # at the remote centre of motion, z along the needle
TIP_FRAME = "needle_tip"  # at the tip, same orientation as the pivot frame


def _stamp(msg_ts, t_ns: int) -> None:
    msg_ts.seconds, msg_ts.nanos = divmod(int(t_ns), 1_000_000_000)


def log_bytes(t_ns: int, ev: dict) -> bytes:
    """One event as a serialised foxglove.Log at `t_ns`."""
    cls = registry().message_class("foxglove.Log")
    text = str(ev.get("text", ""))
    dur = float(ev.get("duration_s") or 0.0)
    if dur > 0:
        text += f" (for {dur!r} s)"
    source, kind = str(ev.get("source", "") or ""), str(ev.get("kind", "") or "")
    msg = cls(level=LOG_LEVELS.get(str(ev.get("severity", "info")).lower(), 2), message=text,
              name=f"{source}/{kind}" if kind else source)
    _stamp(msg.timestamp, t_ns)
    return msg.SerializeToString()


def event_from_log(msg) -> dict:
    """The event dict of a decoded foxglove.Log (inverse of `log_bytes`)."""
    text, dur = msg.message, 0.0
    m = _EXTENT.search(text)
    if m:
        text, dur = text[: m.start()], float(m.group(1))
    source, _, kind = msg.name.rpartition("/")
    return {"kind": kind, "severity": _SEVERITY.get(int(msg.level), "info"), "text": text,
            "duration_s": dur, "source": source}


def needle_quaternions(direction: np.ndarray) -> np.ndarray:
    """(n, 4) x, y, z, w rotating +z onto each unit needle direction (n, 3); the half-way
    quaternion, with a fixed axis (x) where the needle points straight down."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    w = 1.0 + d[:, 2]
    q = np.column_stack([-d[:, 1], d[:, 0], np.zeros(len(d)), w])
    flip = w < 1e-9
    q[flip] = [1.0, 0.0, 0.0, 0.0]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def frame_transforms(t_ns: np.ndarray, pivot: np.ndarray, tip: np.ndarray, direction: np.ndarray) -> list[bytes]:
    """world -> pivot (at the pivot, z along the needle) and pivot -> needle_tip, one
    FrameTransforms per pose; the rotations are computed for all poses at once."""
    reg = registry()
    cls = reg.message_class("foxglove.FrameTransforms")
    q = needle_quaternions(direction)
    along = np.einsum("ij,ij->i", np.asarray(tip) - np.asarray(pivot), direction / np.linalg.norm(direction, axis=1, keepdims=True))
    out = []
    for i, t in enumerate(np.asarray(t_ns, dtype=np.int64).tolist()):
        msg = cls()
        a = msg.transforms.add(parent_frame_id=WORLD_FRAME, child_frame_id=PIVOT_FRAME)
        _stamp(a.timestamp, t)
        a.translation.x, a.translation.y, a.translation.z = (float(v) for v in pivot[i])
        a.rotation.x, a.rotation.y, a.rotation.z, a.rotation.w = (float(v) for v in q[i])
        b = msg.transforms.add(parent_frame_id=PIVOT_FRAME, child_frame_id=TIP_FRAME)
        _stamp(b.timestamp, t)
        b.translation.z = float(along[i])
        b.rotation.w = 1.0
        out.append(msg.SerializeToString())
    return out


LINK_COLOR = (0.17, 0.63, 0.17, 1.0)
NEEDLE_COLOR = (0.9, 0.9, 0.9, 1.0)
ARCH_COLOR = (0.63, 0.63, 0.63, 1.0)
PIVOT_COLOR = (1.0, 0.5, 0.05, 1.0)
TIP_COLOR = (0.84, 0.15, 0.16, 1.0)


def scene_updates(t_ns: np.ndarray, links: np.ndarray, needle: np.ndarray, pivot: np.ndarray, tip: np.ndarray,
                  arch: np.ndarray) -> list[bytes]:
    """One SceneUpdate per pose: entity `robot` in the world frame with the links and the
    needle as line strips, the arch, and spheres at the pivot and the tip."""
    cls = registry().message_class("foxglove.SceneUpdate")
    out = []
    line_strip = 0  # LinePrimitive.Type.LINE_STRIP
    for i, t in enumerate(np.asarray(t_ns, dtype=np.int64).tolist()):
        msg = cls()
        ent = msg.entities.add(frame_id=WORLD_FRAME, id="robot")
        _stamp(ent.timestamp, t)
        for strip, color, width in [*((s, LINK_COLOR, 0.005) for s in links[i]), (needle[i], NEEDLE_COLOR, 0.0025),
                                    (arch, ARCH_COLOR, 0.004)]:
            ln = ent.lines.add(type=line_strip, thickness=width)
            ln.pose.orientation.w = 1.0
            ln.color.r, ln.color.g, ln.color.b, ln.color.a = color
            for p in strip:
                ln.points.add(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        for at, color, size in ((pivot[i], PIVOT_COLOR, 0.008), (tip[i], TIP_COLOR, 0.006)):
            sp = ent.spheres.add()
            sp.pose.position.x, sp.pose.position.y, sp.pose.position.z = (float(v) for v in at)
            sp.pose.orientation.w = 1.0
            sp.size.x = sp.size.y = sp.size.z = size
            sp.color.r, sp.color.g, sp.color.b, sp.color.a = color
        out.append(msg.SerializeToString())
    return out
