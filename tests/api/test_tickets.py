"""Viewer tickets: valid only for their recording, until they expire, with the key
that signed them; the key file is made once and kept private."""

from __future__ import annotations

import stat

import pytest

from mrlab.api import tickets
from mrlab.errors import Unauthorized
from mrlab.services.keys import load_key

KEY = b"k" * 32


def test_a_ticket_opens_its_resource_only():
    t = tickets.issue(KEY, "abc123", "rrd|run_a||", now_s=1000.0)
    assert tickets.check(KEY, t, "rrd|run_a||", now_s=1000.0 + tickets.TICKET_TTL_S - 1) == "abc123"
    for resource in ("rrd|run_b||", "rrd|run_a|chirp|", "rrd|run_a||run_b"):
        with pytest.raises(Unauthorized, match="does not match"):
            tickets.check(KEY, t, resource, now_s=1000.0)
    with pytest.raises(Unauthorized, match="expired"):
        tickets.check(KEY, t, "rrd|run_a||", now_s=1000.0 + tickets.TICKET_TTL_S + 1)
    with pytest.raises(Unauthorized, match="does not match"):
        tickets.check(b"other" * 8, t, "rrd|run_a||", now_s=1000.0)


@pytest.mark.parametrize("bad", ["", "x", "a.b.c", "abc.12.", "abc..mac", "a.1.2.3"])
def test_malformed_tickets_are_refused(bad):
    with pytest.raises(Unauthorized):
        tickets.check(KEY, bad, "rrd|run_a||", now_s=0.0)


def test_a_forged_id_breaks_the_signature():
    t = tickets.issue(KEY, "abc123", "rrd|run_a||", now_s=0.0)
    forged = "admin1" + t[len("abc123"):]
    with pytest.raises(Unauthorized):
        tickets.check(KEY, forged, "rrd|run_a||", now_s=0.0)


def test_key_file_is_made_once_and_private(tmp_path):
    k1 = load_key(None, tmp_path)
    assert k1 == load_key(None, tmp_path) and len(k1) >= 32
    assert stat.S_IMODE((tmp_path / "secret.key").stat().st_mode) == 0o600
    assert load_key("configured", tmp_path) == b"configured"
