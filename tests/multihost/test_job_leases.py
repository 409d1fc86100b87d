"""Job ownership across hosts: a claim is exclusive, a live lease is never taken, an
expired one is (by one host), the owner's heartbeat keeps it, a host that lost its lease
cannot record a result over the new owner's; concurrent claim_next calls (SKIP LOCKED on
PostgreSQL) hand every job to exactly one claimant. On SQLite and PostgreSQL."""

from __future__ import annotations

import threading
from datetime import timedelta

from mrlab.services import jobs
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Job


def _queue(cat: Catalog, n: int = 1) -> list[str]:
    with cat.session() as s:
        return [jobs.queue_job(s, "validate", run_id=f"run_{i}").id for i in range(n)]


def _expire(cat: Catalog, job_id: str) -> None:
    with cat.session() as s:
        s.get(Job, job_id).lease_expires_at = jobs.utcnow() - timedelta(seconds=1)


def test_claim_is_exclusive_and_leases_are_honoured(catalog_url):
    cat = Catalog(catalog_url)
    (jid,) = _queue(cat)
    won = []
    threads = [threading.Thread(target=lambda w=w: won.append(w) if jobs.claim(cat, jid, who=w) else None)
               for w in ("hostA:1", "hostB:2", "hostC:3", "hostD:4")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(won) == 1
    first = won[0]
    assert not jobs.claim(cat, jid, who="hostZ:9")  # its lease is live
    assert jobs.claim_next(cat, who="hostZ:9") is None
    before = cat.session
    with before() as s:
        lease = s.get(Job, jid).lease_expires_at
    assert jobs.heartbeat(cat, [jid], who=first) == 1
    assert jobs.heartbeat(cat, [jid], who="hostZ:9") == 0  # only the owner renews
    with cat.session() as s:
        assert s.get(Job, jid).lease_expires_at >= lease
    _expire(cat, jid)  # the owner died: its lease runs out
    assert jobs.claim_next(cat, who="hostZ:9") == jid
    with cat.session() as s:
        job = s.get(Job, jid)
        assert (job.owner, job.attempts, job.status) == ("hostZ:9", 2, "running")
    assert not jobs.finish(cat, jid, "done", who=first)  # the old owner's late result is not recorded
    assert jobs.finish(cat, jid, "done", who="hostZ:9")
    with cat.session() as s:
        assert s.get(Job, jid).status == "done"
    cat.dispose()


def test_concurrent_claim_next_hands_out_each_job_once(catalog_url):
    cat = Catalog(catalog_url)
    ids = _queue(cat, 24)
    got: dict[str, list[str]] = {}
    lock = threading.Lock()

    def worker(who: str) -> None:
        while (jid := jobs.claim_next(cat, who=who)) is not None:
            with lock:
                got.setdefault(jid, []).append(who)

    threads = [threading.Thread(target=worker, args=(f"host{i}:{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got) == sorted(ids)
    assert all(len(v) == 1 for v in got.values()), got
    cat.dispose()


def test_a_fresh_queued_job_is_left_to_its_host(catalog_url):
    cat = Catalog(catalog_url)
    (jid,) = _queue(cat)
    assert jobs.claim_next(cat, who="other:1", min_queued_s=30) is None
    assert jobs.claim_next(cat, who="other:1") == jid
    cat.dispose()
