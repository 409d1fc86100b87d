"""Lease length, heartbeat and poll period are settings (`MRLAB_JOB_*`): read from the
environment, refused with a message naming the variable when out of range, and used by
the service's job keeper (a job held past its lease stays owned because the keeper renews
it at the configured heartbeat)."""

from __future__ import annotations

import time

import pytest
from pydantic import ValidationError

from mrlab.services import jobs
from mrlab.settings import JOB_HEARTBEAT_S, JOB_LEASE_S, JOB_POLL_S, Settings
from mrlab.store.catalog.tables import Job


def test_defaults_and_environment(monkeypatch, tmp_path):
    st = Settings(data_dir=tmp_path)
    assert (st.job_lease_s, st.job_heartbeat_s, st.job_poll_s) == (JOB_LEASE_S, JOB_HEARTBEAT_S, JOB_POLL_S)
    assert jobs.LEASE_S == JOB_LEASE_S  # one source of the default
    monkeypatch.setenv("MRLAB_JOB_LEASE_S", "30")
    monkeypatch.setenv("MRLAB_JOB_HEARTBEAT_S", "5")
    monkeypatch.setenv("MRLAB_JOB_POLL_S", "2.5")
    st = Settings(data_dir=tmp_path)
    assert (st.job_lease_s, st.job_heartbeat_s, st.job_poll_s) == (30.0, 5.0, 2.5)


@pytest.mark.parametrize(("env", "field", "says"), [
    ({"MRLAB_JOB_LEASE_S": "0"}, "job_lease_s", "greater than or equal to 1"),
    ({"MRLAB_JOB_LEASE_S": "soon"}, "job_lease_s", "valid number"),
    ({"MRLAB_JOB_HEARTBEAT_S": "0"}, "job_heartbeat_s", "greater than 0"),
    ({"MRLAB_JOB_HEARTBEAT_S": "40"}, "job_heartbeat_s", "at most half of job_lease_s (60 s, MRLAB_JOB_LEASE_S)"),
    ({"MRLAB_JOB_LEASE_S": "10", "MRLAB_JOB_HEARTBEAT_S": "6"}, "job_heartbeat_s", "at most half"),
    ({"MRLAB_JOB_POLL_S": "0"}, "job_poll_s", "greater than or equal to 0.1"),
    ({"MRLAB_ORPHAN_GRACE_S": "5"}, "orphan_grace_s", "greater than or equal to 60"),
    ({"MRLAB_SWEEP_INTERVAL_S": "-1"}, "sweep_interval_s", "greater than or equal to 0"),
])
def test_bad_values_are_refused_naming_the_setting(monkeypatch, tmp_path, env, field, says):
    secret = "postgresql+psycopg://mrlab:hunter2-secret@db/mrlab"
    monkeypatch.setenv("MRLAB_DATABASE_URL", secret)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ValidationError) as err:
        Settings(data_dir=tmp_path)
    text = str(err.value)
    assert field in text and says in text, text
    assert "hunter2" not in text  # the error shows the bad value, not the other settings


def test_keeper_renews_at_the_configured_heartbeat(tmp_path):
    """A 1 s lease renewed every 0.1 s: a job claimed by the service and still running after
    2.5 lease lengths is still this host's, with a lease in the future."""
    from mrlab.services import Services

    st = Settings(data_dir=tmp_path, auto_validate=False, job_lease_s=1, job_heartbeat_s=0.1, job_poll_s=0.2)
    svc = Services(st)
    svc.startup()
    try:
        with svc.catalog.session() as s:
            jid = jobs.queue_job(s, "validate", run_id="run_x").id
        assert jobs.claim(svc.catalog, jid, lease_s=svc.job_lease_s)
        svc._hold(jid)  # as a running job of this process (its body is not run)
        time.sleep(2.5 * st.job_lease_s)
        with svc.catalog.session() as s:
            job = s.get(Job, jid)
            lease = job.lease_expires_at.replace(tzinfo=jobs.utcnow().tzinfo)
        assert job.status == "running" and job.owner == jobs.owner()
        assert lease > jobs.utcnow()
        assert jobs.claim_next(svc.catalog, who="other:1") is None  # never taken from a live owner
    finally:
        svc._keeper_stop.set()
        svc.shutdown()
