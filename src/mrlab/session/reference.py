"""A session's reference inputs: a protocol (mrlab.protocols) sampled once at the loop
rate before the loop starts (so a cycle only indexes lists), checked against the limits
as a whole; or no protocol (manual commands)."""

from __future__ import annotations

import numpy as np

from mrlab.errors import CommandRefused, InvalidRequest
from mrlab.session import safety
from mrlab.session.models import Collaborative, ModeSpec, SessionRequest
from mrlab.session.modes import Reference
from mrlab.units import PSI_PA

# The reference is sampled into lists before the loop starts (a cycle only indexes them):
# bound its size so a long protocol at a high rate cannot take the service's memory.
MAX_REFERENCE_SAMPLES = 4_000_000  # 4000 s at 1 kHz, ~0.5 GB at most


def build_reference(request: SessionRequest, limits: safety.Limits) -> tuple[Reference, object | None]:
    """(Reference, protocol or None) for a request; InvalidRequest naming the field for an
    unknown protocol, an unknown or bad protocol option or a reference too long to hold,
    CommandRefused if its reference leaves the limits."""
    if request.protocol is None:
        return Reference(n=0), None
    from mrlab.protocols import get_protocol

    try:
        proto = get_protocol(request.protocol)
    except ValueError as err:
        raise InvalidRequest(str(err), field="protocol") from None
    opts = request.protocol_options
    for key in opts:
        if key not in proto.params:
            raise InvalidRequest(f"protocol {proto.name} has no parameter {key!r}; known: {', '.join(sorted(proto.params))}",
                                 field=f"protocol_options.{key}")  # fmt: skip
    try:
        if opts:
            proto = proto.with_params(**opts)
        dur = request.duration_s if request.duration_s is not None else proto.duration_s
        if not dur * request.rate_hz <= MAX_REFERENCE_SAMPLES:
            where = "duration_s" if request.duration_s is not None else "protocol_options.duration_s" if "duration_s" in opts else "rate_hz"
            raise InvalidRequest(f"{dur:g} s at {request.rate_hz:g} Hz is more than {MAX_REFERENCE_SAMPLES} reference "
                                 "samples; shorten the protocol or lower the rate", field=where)  # fmt: skip
        return reference_from_protocol(proto, request.rate_hz, limits, request.duration_s), proto
    except (ValueError, ArithmeticError, TypeError) as err:  # a parameter the protocol cannot use
        raise InvalidRequest(f"protocol {proto.name}: {err}", field="protocol_options") from None


def reference_from_protocol(proto, rate_hz: float, limits: safety.Limits, duration_s: float | None = None) -> Reference:
    """Sample a protocol's reference inputs (`mrlab.protocols.Protocol.reference`) at the
    loop rate into the engine's Reference: the human column is the driving master's
    trajectory (or the operator's push on force axes), the motor column what the motor
    master superposes. CommandRefused if a trajectory leaves the stroke or velocity limits
    (the motor column as superposed motion: `safety.check_superposed`)."""
    r = proto.reference(rate_hz)
    n = r.t_s.shape[0]
    if duration_s is not None:
        n = min(n, max(1, int(round(duration_s * rate_hz))))
    t = r.t_s[:n]
    ref = Reference(n=n)
    for i in range(3):
        if r.human_force[i]:
            if i != 2:
                raise CommandRefused(f"protocol {proto.name!r}: a force input is only supported on z", limit="protocol")
            ref.force = r.human[:n, i].tolist()
        else:
            safety.check_trajectory(limits, i, t, r.human[:n, i])
            ref.master[i] = r.human[:n, i].tolist()
        if np.any(r.motor_m[:n, i] != 0):
            safety.check_superposed(limits, i, t, r.motor_m[:n, i])
            ref.assist[i] = r.motor_m[:n, i].tolist()
    if np.any(r.pressure_loop[:n] != 0):
        raise CommandRefused(f"protocol {proto.name!r}: scheduled pressure loops are not supported live", limit="protocol")
    if r.angle_ref_rad is not None:
        ref.angles = (r.angle_ref_rad[:n, 0].tolist(), r.angle_ref_rad[:n, 1].tolist())
    ref.markers = [(m.t_s, m.text, m.duration_s) for m in r.markers if m.t_s <= t[-1]]
    ref.setup_changes = [(c.t_s, c.what, c.value) for c in r.setup_changes]
    return ref


def natural_mode(proto) -> ModeSpec:
    """The mode a protocol was designed for: collaborative with its supervision (C1-C3),
    else manual (the human master drives, on the simulator a simulated operator)."""
    if proto is None:
        return ModeSpec(mode="digital")
    sup = dict(proto.supervision)
    if proto.kind == "penetration":
        return ModeSpec(mode="collaborative")
    if proto.kind == "virtual_fixture" or "fault_sigma_pa" in sup:
        return ModeSpec(mode="collaborative", collaborative=Collaborative(
            virtual_fixture=True, sigma_pa=sup.get("fault_sigma_pa", 3 * PSI_PA)))
    if proto.kind == "angle_compensation" or sup.get("angle_feedback"):
        return ModeSpec(mode="collaborative", collaborative=Collaborative(
            angle_feedback_at_s=float(proto.params.get("feedback_on_s", 0.0)),
            angle_gain_p=sup.get("kp_theta", 0.4), angle_gain_i_hz=sup.get("ki_theta", 2.0),
            angle_limit_rad=sup.get("limit_rad", 0.2)))
    return ModeSpec(mode="manual")
