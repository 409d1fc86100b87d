"""A session's reference inputs: a protocol (mrlab.protocols) sampled once at the loop
rate before the loop starts (so a cycle only indexes lists), checked against the limits
as a whole; or no protocol (manual commands)."""

from __future__ import annotations

import dataclasses

from mrlab.devices import safety
from mrlab.devices.modes import Reference, natural_settings, reference_from_protocol
from mrlab.errors import InvalidRequest
from mrlab.protocols import get_protocol
from mrlab.session.messages import Collaborative, ModeSpec, SessionRequest

__all__ = ["MAX_REFERENCE_SAMPLES", "build_reference", "natural_mode", "reference_from_protocol"]

# The reference is sampled into lists before the loop starts (a cycle only indexes them):
# bound its size so a long protocol at a high rate cannot take the service's memory.
MAX_REFERENCE_SAMPLES = 4_000_000  # 4000 s at 1 kHz, ~0.5 GB at most


def build_reference(request: SessionRequest, limits: safety.Limits) -> tuple[Reference, object | None]:
    """(Reference, protocol or None) for a request; InvalidRequest naming the field for an
    unknown protocol, an unknown or bad protocol option or a reference too long to hold,
    CommandRefused if its reference leaves the limits."""
    if request.protocol is None:
        return Reference(n=0), None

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


def natural_mode(proto) -> ModeSpec:
    """The mode a protocol was designed for (`mrlab.devices.modes.natural_settings`) as the API's model."""
    s = natural_settings(proto)
    return ModeSpec(mode=s.mode, sources=dict(s.sources) if s.sources else None,  # type: ignore[arg-type]
                    collaborative=Collaborative(**dataclasses.asdict(s.collaborative)))
