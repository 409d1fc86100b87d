"""Short-lived signed tickets: a page authorises its own sub-requests (the web viewer's
fetch of a recording, which carries neither header nor cookie) without putting the
bearer token in a URL. A ticket names the token that asked, what it opens and when it
expires, signed with the service's key (HMAC-SHA256)."""

from __future__ import annotations

import base64
import hashlib
import hmac
import time

from mrlab.errors import Unauthorized

TICKET_TTL_S = 3600.0
SESSION_RESOURCE = "browser-session"  # what a browser's session cookie opens: GET pages, as its token


def _sign(key: bytes, payload: str) -> str:
    mac = hmac.new(key, payload.encode(), hashlib.sha256).digest()[:18]
    return base64.urlsafe_b64encode(mac).decode()


def issue(key: bytes, token_id: str, resource: str, *, ttl_s: float = TICKET_TTL_S, now_s: float | None = None) -> str:
    """A ticket for `resource` on behalf of `token_id`, valid for `ttl_s`."""
    expires = int((time.time() if now_s is None else now_s) + ttl_s)
    return f"{token_id}.{expires}.{_sign(key, f'{token_id}|{expires}|{resource}')}"


def check(key: bytes, ticket: str, resource: str, *, now_s: float | None = None) -> str:
    """The token id of a valid ticket for `resource`; Unauthorized otherwise."""
    parts = ticket.split(".")
    if len(parts) != 3 or not parts[1].isdigit():
        raise Unauthorized("malformed ticket: open the viewer page again")
    token_id, expires, mac = parts
    if not hmac.compare_digest(mac, _sign(key, f"{token_id}|{expires}|{resource}")):
        raise Unauthorized("ticket does not match this recording: open the viewer page again")
    if int(expires) < (time.time() if now_s is None else now_s):
        raise Unauthorized("ticket expired: reload the viewer page")
    return token_id


def issue_session(key: bytes, token_id: str, *, ttl_s: float, now_s: float | None = None) -> str:
    """The browser session cookie's value: a signed, expiring reference to the token (never
    the bearer secret itself), checked by `check_session` and the token's revocation."""
    return issue(key, token_id, SESSION_RESOURCE, ttl_s=ttl_s, now_s=now_s)


def check_session(key: bytes, value: str, *, now_s: float | None = None) -> str:
    """The token id of a valid session cookie; Unauthorized (say: open the page with
    ?token= again) otherwise."""
    try:
        return check(key, value, SESSION_RESOURCE, now_s=now_s)
    except Unauthorized as err:
        raise Unauthorized(f"browser session: {err.detail.split(':')[0]}; open the page with ?token= again") from None
