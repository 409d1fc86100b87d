"""Catalog tables: runs and their channels and metadata audit, uploads, tokens, jobs,
validations and verdicts. Times are Unix nanoseconds (BigInteger) unless named `_at` (timezone-aware)."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    BigInteger,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class Run(Base):
    """One run: an ingested log, a simulation or a live session, stored as one MCAP."""

    __tablename__ = "runs"
    # the baseline lookup (`lite.baseline_id`): newest of a rig and kind
    __table_args__ = (Index("ix_runs_rig_kind_start", "rig", "kind", "start_ns"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    source: Mapped[str] = mapped_column(String(16))  # upload | simulation | session | scan
    rig: Mapped[str] = mapped_column(String(128), index=True)
    kind: Mapped[str | None] = mapped_column(String(32), index=True)
    kind_detected: Mapped[bool] = mapped_column(Boolean, default=False)
    tubing_length_m: Mapped[float | None] = mapped_column(Float)
    fluid: Mapped[str | None] = mapped_column(String(64))
    operator: Mapped[str | None] = mapped_column(String(128))
    notes: Mapped[str | None] = mapped_column(Text)
    simulated: Mapped[bool] = mapped_column(Boolean, default=False)
    recovered: Mapped[bool] = mapped_column(Boolean, default=False)
    start_ns: Mapped[int | None] = mapped_column(BigInteger, index=True)
    end_ns: Mapped[int | None] = mapped_column(BigInteger)
    message_count: Mapped[int] = mapped_column(BigInteger, default=0)
    mcap_path: Mapped[str] = mapped_column(String(512))
    mcap_bytes: Mapped[int] = mapped_column(BigInteger, default=0)
    upload_id: Mapped[str | None] = mapped_column(ForeignKey("uploads.id"), index=True)
    session_id: Mapped[str | None] = mapped_column(String(64), index=True)  # the live session it recorded
    verdict: Mapped[str | None] = mapped_column(String(16), index=True)  # latest overall
    spec_version: Mapped[str | None] = mapped_column(String(32))
    metadata_json: Mapped[str] = mapped_column(Text, default="{}")
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    # a digital twin run: the id of the real run it was fitted to and re-simulates (mrlab.twin)
    twin_of: Mapped[str | None] = mapped_column(String(32), index=True, default=None)

    channels: Mapped[list[Channel]] = relationship(back_populates="run", cascade="all, delete-orphan", order_by="Channel.topic")
    tags: Mapped[list[RunTag]] = relationship(back_populates="run", cascade="all, delete-orphan")


class RunTag(Base):
    __tablename__ = "run_tags"

    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    tag: Mapped[str] = mapped_column(String(64), primary_key=True, index=True)
    run: Mapped[Run] = relationship(back_populates="tags")


class RunAudit(Base):
    """One mended metadata field of a run, or its deletion (field `deleted`): who (token
    name), when, the old and new text. No foreign key: the trail outlives a deleted run."""

    __tablename__ = "run_audit"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(String(32), index=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    who: Mapped[str] = mapped_column(String(128))
    token_id: Mapped[str | None] = mapped_column(String(16))
    field: Mapped[str] = mapped_column(String(64))
    old_value: Mapped[str | None] = mapped_column(Text)
    new_value: Mapped[str | None] = mapped_column(Text)


class Channel(Base):
    """One MCAP channel of a run, from the file's summary."""

    __tablename__ = "channels"
    __table_args__ = (UniqueConstraint("run_id", "channel_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    channel_id: Mapped[int] = mapped_column(Integer)
    topic: Mapped[str] = mapped_column(String(256), index=True)
    schema_name: Mapped[str] = mapped_column(String(256))
    message_encoding: Mapped[str] = mapped_column(String(64))
    message_count: Mapped[int] = mapped_column(BigInteger, default=0)
    start_ns: Mapped[int | None] = mapped_column(BigInteger)
    end_ns: Mapped[int | None] = mapped_column(BigInteger)
    run: Mapped[Run] = relationship(back_populates="channels")


class Upload(Base):
    """An accepted upload, kept beside the runs; its checksum makes re-uploads idempotent."""

    __tablename__ = "uploads"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    filename: Mapped[str] = mapped_column(String(512))
    content_type: Mapped[str | None] = mapped_column(String(128))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    path: Mapped[str] = mapped_column(String(512), index=True)  # the bucket sweep asks whether a row names a key
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Token(Base):
    """A bearer token of a rig or a person: scopes, hashed secret, never the secret."""

    __tablename__ = "tokens"

    id: Mapped[str] = mapped_column(String(16), primary_key=True)
    name: Mapped[str] = mapped_column(String(128), index=True)
    scopes: Mapped[str] = mapped_column(String(128))  # comma-separated
    secret_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    last_used_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))


class Job(Base):
    """A durable job (large ingest, post-ingest validation): status and the result or the
    problem. Queued in the catalog, so a job a crash interrupted resumes at the next start;
    `owner` (host:pid) and `lease_expires_at` say who runs it (for multi-host workers),
    `attempts` how often it was started (a job that keeps crashing is given up)."""

    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))  # ingest | validate
    status: Mapped[str] = mapped_column(String(16), index=True)  # queued|running|done|failed
    run_id: Mapped[str | None] = mapped_column(String(32), index=True)
    upload_id: Mapped[str | None] = mapped_column(String(32), index=True)  # the upload clean-up's lookup
    params_json: Mapped[str] = mapped_column(Text, default="{}")
    problem_json: Mapped[str | None] = mapped_column(Text)  # a failed job's services.jobs.JobError (JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    owner: Mapped[str | None] = mapped_column(String(128))
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")


class CatalogIdentity(Base):
    """The catalog's id (one row, key 1), also stamped in the data folder's `catalog-id`:
    a service refuses to start on a catalog and a data folder that do not belong together."""

    __tablename__ = "catalog_identity"

    key: Mapped[int] = mapped_column(Integer, primary_key=True)
    catalog_id: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Validation(Base):
    """One validation of a run under a spec version; history is kept across versions."""

    __tablename__ = "validations"
    __table_args__ = (Index("ix_validations_run_spec", "run_id", "spec_version"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    spec_version: Mapped[str] = mapped_column(String(32))
    spec_digest: Mapped[str] = mapped_column(String(64))
    # digest of what the run's verdicts depend on besides data and spec: its metadata and
    # baseline; a cached validation is reused only while it matches (mended runs re-run)
    meta_digest: Mapped[str | None] = mapped_column(String(64))
    kind: Mapped[str | None] = mapped_column(String(32))
    kind_detected: Mapped[bool] = mapped_column(Boolean, default=False)
    detection_reason: Mapped[str | None] = mapped_column(Text)
    overall: Mapped[str] = mapped_column(String(16))
    n_pass: Mapped[int] = mapped_column(Integer, default=0)
    n_fail: Mapped[int] = mapped_column(Integer, default=0)
    n_inconclusive: Mapped[int] = mapped_column(Integer, default=0)
    n_not_applicable: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    status_reason: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    verdicts: Mapped[list[VerdictRow]] = relationship(cascade="all, delete-orphan", order_by="VerdictRow.id")


class VerdictRow(Base):
    """One check result of a validation: value, threshold, margin, spec IDs, evidence window."""

    __tablename__ = "verdicts"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    validation_id: Mapped[int] = mapped_column(ForeignKey("validations.id", ondelete="CASCADE"), index=True)
    run_id: Mapped[str] = mapped_column(String(32), index=True)
    check_id: Mapped[str] = mapped_column(String(128), index=True)
    spec_ids: Mapped[str] = mapped_column(String(128))
    status: Mapped[str] = mapped_column(String(16))
    value: Mapped[float | None] = mapped_column(Float)
    threshold: Mapped[float | None] = mapped_column(Float)
    unit: Mapped[str | None] = mapped_column(String(16))
    margin: Mapped[float | None] = mapped_column(Float)
    window_start_s: Mapped[float | None] = mapped_column(Float)
    window_end_s: Mapped[float | None] = mapped_column(Float)
    reason: Mapped[str | None] = mapped_column(Text)
    details_json: Mapped[str] = mapped_column(Text, default="{}")


from mrlab.store.catalog import report_tables  # noqa: E402,F401  (registers the reports table on Base)
