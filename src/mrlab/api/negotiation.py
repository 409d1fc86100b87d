"""`Accept` negotiation for routes with more than one representation (a report as HTML,
JSON or JUnit XML; a topic window as JSON, CSV or Arrow): an explicit `?format=` wins, else
the best-rated type the client accepts (RFC 9110 12.5.1: q-values, `type/*`, `*/*`; ties
go to the route's order). A client that accepts none of them gets 406, listing them."""

from __future__ import annotations

from mrlab.errors import NotAcceptable


def _ranges(accept: str) -> list[tuple[str, str, float]]:
    """(type, subtype, q) of every media range of an Accept header (bad q-values: 0)."""
    out = []
    for part in accept.split(","):
        media, *params = (p.strip() for p in part.split(";"))
        if not media:
            continue
        kind, _, sub = media.lower().partition("/")
        q = 1.0
        for p in params:
            name, _, value = p.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = min(1.0, max(0.0, float(value)))
                except ValueError:
                    q = 0.0
        out.append((kind, sub or "*", q))
    return out


def quality(accept: str, media_type: str) -> float:
    """How much a client sending `accept` wants `media_type`: the q of the most specific
    range that matches it (0 when none does)."""
    kind, _, sub = media_type.split(";")[0].strip().lower().partition("/")
    best, rank = 0.0, -1
    for k, s, q in _ranges(accept):
        r = 2 if (k, s) == (kind, sub) else 1 if (k == kind and s == "*") else 0 if (k, s) == ("*", "*") else -1
        if r > rank:
            best, rank = q, r
    return best if rank >= 0 else 0.0


def negotiate(accept: str | None, offered: dict[str, str], *, chosen: str | None = None) -> str:
    """The format key (of `offered`: key -> media type, in the route's order of preference)
    to answer in. `chosen` (an explicit `?format=`) wins if the client accepts it."""
    if not accept or not accept.strip():
        return chosen or next(iter(offered))
    if chosen is not None:
        if quality(accept, offered[chosen]) > 0:
            return chosen
        raise NotAcceptable(f"format={chosen} answers {offered[chosen].split(';')[0]}, which Accept: {accept!r} "
                            "does not accept", field="format")
    scored = [(quality(accept, media), -i, key) for i, (key, media) in enumerate(offered.items())]
    q, _, key = max(scored)
    if q <= 0:
        raise NotAcceptable(f"none of {', '.join(m.split(';')[0] for m in offered.values())} is acceptable to "
                            f"Accept: {accept!r}", field="accept")
    return key
