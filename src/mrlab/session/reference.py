"""A session's reference inputs: a protocol (mrlab.protocols) sampled once at the loop
rate before the loop starts (so a cycle only indexes lists), checked against the limits
as a whole; or no protocol (manual commands)."""

from __future__ import annotations

import numpy as np

from mrlab.errors import CommandRefused
from mrlab.session import safety
from mrlab.session.models import SessionRequest
from mrlab.session.modes import Reference


def build_reference(request: SessionRequest, limits: safety.Limits) -> Reference:
    if request.protocol is None:
        return Reference(n=0)
    try:
        from mrlab.protocols import get_protocol
    except ImportError as exc:
        raise ValueError(f"protocol {request.protocol!r}: mrlab.protocols is not available ({exc})") from exc
    try:
        proto = get_protocol(request.protocol, **request.protocol_options)
    except KeyError as exc:
        raise ValueError(f"unknown protocol {request.protocol!r}: {exc}") from None
    return reference_from_inputs(proto, request.rate_hz, limits, request.duration_s)


def reference_from_inputs(proto, rate_hz: float, limits: safety.Limits, duration_s: float | None = None) -> Reference:
    """Sample a protocol's reference inputs at `rate_hz` (see `_inputs`) into a Reference;
    CommandRefused if a master trajectory leaves the stroke or velocity limits."""
    dur = float(duration_s if duration_s is not None else proto.duration_s)
    n = max(1, int(round(dur * rate_hz)))
    t = np.arange(n) / rate_hz
    inp = _inputs(proto, t)
    ref = Reference(n=n)
    for i, ax in enumerate(("q1", "q2", "z")):
        m = inp.get(f"master_{ax}")
        if m is not None:
            safety.check_trajectory(limits, i, t, m)
            ref.master[i] = np.asarray(m, dtype=float).tolist()
        a = inp.get(f"assist_{ax}")
        if a is not None:
            ref.assist[i] = np.asarray(a, dtype=float).tolist()
    if inp.get("force") is not None:
        ref.force = np.asarray(inp["force"], dtype=float).tolist()
    if inp.get("theta") is not None and inp.get("phi") is not None:
        ref.angles = (np.asarray(inp["theta"], float).tolist(), np.asarray(inp["phi"], float).tolist())
    ref.switch_at_s = inp.get("switch_at_s")
    ref.markers = list(inp.get("markers", []))
    if all(x is None for x in ref.master) and ref.force is None:
        raise CommandRefused(f"protocol {getattr(proto, 'name', proto)!r} gives no master reference", limit="protocol")
    return ref


def _inputs(proto, t: np.ndarray) -> dict:
    """Protocol -> {'master_q1'.., 'assist_z'.., 'force', 'theta', 'phi', 'switch_at_s',
    'markers'}; adapts the protocol objects of mrlab.protocols."""
    return proto.session_inputs(t)
