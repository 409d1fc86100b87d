"""Query parameters a route does not take are refused (422 naming the parameter), not
ignored: `?rigg=x` on the run listing would otherwise answer every run."""

from __future__ import annotations

from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.requests import HTTPConnection

from mrlab.errors import InvalidRequest


def _names(dependant) -> set[str]:
    """The query parameter names of a dependant and of everything it depends on."""
    out = {getattr(f, "alias", None) or f.name for f in dependant.query_params}
    for sub in dependant.dependencies:
        out |= _names(sub)
    return out


def _allowed(route: APIRoute | APIWebSocketRoute) -> frozenset[str]:
    """The route's query parameter names, worked out once and kept on the route."""
    names = route.__dict__.get("_mrlab_query_names")
    if names is None:
        names = route.__dict__["_mrlab_query_names"] = frozenset(_names(route.dependant))
    return names


async def reject_unknown_query(conn: HTTPConnection) -> None:
    """App-wide dependency: a 422 for the first query parameter the matched route lacks."""
    route = conn.scope.get("route")
    if not isinstance(route, (APIRoute, APIWebSocketRoute)) or not conn.query_params:
        return
    allowed = _allowed(route)
    for name in conn.query_params:
        if name not in allowed:
            takes = ", ".join(sorted(allowed)) or "none"
            raise InvalidRequest(f"unknown query parameter {name!r}; this route takes: {takes}", field=name)
