"""One Settings object: `MRLAB_*` environment variables, then an optional TOML file, then
defaults. Built by `get_settings()` and handed in through dependencies, never at import.
A plain pydantic model fed by `settings_env` (the sources pydantic-settings would read, the
same way: keyword arguments over the environment over the TOML file; its import cost
~0.15 CPU s on every `mrlab` command, issue 19)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from mrlab.ingest.limits import DEFAULT as LIMITS
from mrlab.ingest.limits import Limits
from mrlab.settings_env import default_catalog_url, env_values, toml_values
from mrlab.store.cache import CACHE_MAX_BYTES

# job leases (mrlab.services.jobs): a running job's owner renews its lease every heartbeat; a
# lease that runs out means its owner died, and any host (polling every JOB_POLL_S) takes the job
JOB_LEASE_S = 60.0
JOB_HEARTBEAT_S = JOB_LEASE_S / 4
JOB_POLL_S = 15.0
ORPHAN_GRACE_S = 3600.0  # an uncatalogued run or upload object this old may be swept (store.sweep)
SWEEP_INTERVAL_S = 3600.0  # how often a host sweeps the bucket and its temp files (0: at start-up only)


class Settings(BaseModel):
    """Service configuration. Embedded defaults: SQLite catalog and run files in
    `./data`, simulator adapter, bound to 127.0.0.1."""

    # as pydantic-settings' BaseSettings had it: defaults validated too, unknown names ignored
    model_config = ConfigDict(extra="ignore", validate_default=True, arbitrary_types_allowed=True)

    def __init__(self, **values: Any) -> None:
        """Keyword arguments first, then `MRLAB_<name>` (case-insensitive), then the TOML file."""
        super().__init__(**{**toml_values(), **env_values(type(self).model_fields), **values})

    data_dir: Path = Field(default=Path("data"), description="Local data folder (runs, catalog, uploads).")
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default sqlite in data_dir.")
    store_url: str | None = Field(default=None, description="Run file store; default the data folder.")
    cache_max_bytes: int = Field(default=CACHE_MAX_BYTES, ge=64 * 1024**2, description=(
        "One bound, bytes, for the local caches: copies of S3 run and upload files and the exported "
        "`.rrd` files under data_dir/cache (least recently used go first)."))
    job_lease_s: float = Field(default=JOB_LEASE_S, ge=1, le=24 * 3600, description=(
        "Lease of a running background job, s: a host that does not renew it this long is taken for dead "
        "and another host takes the job over."))
    job_heartbeat_s: float = Field(default=JOB_HEARTBEAT_S, gt=0, description=(
        "How often the owner of a running job renews its lease, s; at most half the lease."))
    job_poll_s: float = Field(default=JOB_POLL_S, ge=0.1, le=3600, description=(
        "How often a host looks for queued jobs and expired leases, s; a queued job is left this long to "
        "the host that queued it."))
    orphan_grace_s: float = Field(default=ORPHAN_GRACE_S, ge=60, description=(
        "Age, s, past which an uncatalogued run or upload object in the bucket (or a temp file) is taken "
        "as left by a failed request and swept: upload objects removed, run objects quarantined."))
    sweep_interval_s: float = Field(default=SWEEP_INTERVAL_S, ge=0, description=(
        "How often, s, a host sweeps the bucket and its temp files for orphans (0: only at start-up)."))
    host: str = "127.0.0.1"
    port: int = 8000
    max_upload_bytes: int = 2 * 1024**3
    background_ingest_bytes: int = 64 * 1024**2
    # -- bounds on one upload's content (mrlab.ingest.limits holds the defaults) --
    max_line_bytes: int = Field(default=LIMITS.line_bytes, ge=1024, le=64 * 1024**2,
                                description="Longest CSV / JSON Lines data line, bytes.")
    max_header_bytes: int = Field(default=LIMITS.header_bytes, ge=256, le=16 * 1024**2,
                                  description="Longest CSV header line, bytes.")
    max_columns: int = Field(default=LIMITS.columns, ge=2, le=100_000,
                             description="Most columns of a table (variables of a .mat file).")
    max_json_depth: int = Field(default=LIMITS.json_depth, ge=1, le=1000,
                                description="Deepest nesting of a JSON Lines record.")
    max_decompressed_bytes: int = Field(default=LIMITS.decompressed_bytes, ge=1024**2,
                                        description="Most bytes a zip archive or a .mat file inflates to.")
    max_compression_ratio: float = Field(default=LIMITS.compression_ratio, ge=1, description=(
        f"Most inflated / stored bytes of a compressed upload, once it inflates past "
        f"{LIMITS.ratio_floor_bytes // 1024**2} MiB."))
    # -- the multipart form around the file --
    max_form_fields: int = Field(default=64, ge=4, le=10_000, description="Most parts of an upload's form.")
    max_form_field_bytes: int = Field(default=64 * 1024, ge=1024, description="Largest text field of a form, bytes.")
    max_form_text_bytes: int = Field(default=1024**2, ge=1024, description="All text fields of a form together, bytes.")
    max_profile_bytes: int = Field(default=1024**2, ge=1024, description="Largest rig profile part, bytes.")
    # -- load: per token, and the ingest pool --
    upload_concurrency_per_token: int = Field(default=4, ge=1, description=(
        "Uploads one token may have in flight at once; more answer 429."))
    upload_rate_per_minute: float = Field(default=120.0, gt=0, description=(
        "Uploads (and simulations) one token may start per minute: a token bucket holding 10 s of the rate "
        "(at least the concurrency); more answer 429."))
    ingest_workers: int = Field(default_factory=lambda: max(1, (os.cpu_count() or 2) // 2), ge=1, le=64,
                                description="Ingests that run at once (others queue); default half the cores.")
    ingest_nice: int = Field(default=10, ge=0, le=19, description=(
        "CPU niceness of ingest threads (Linux), so requests keep their latency; 0 runs them at normal priority."))
    ingest_queue: int = Field(default=16, ge=0, le=10_000, description=(
        "Uploads that may wait for an ingest slot beyond the running ones; one more answers 503 with "
        "Retry-After before its body is stored."))
    ingest_processes: bool | None = Field(default=None, description=(
        "Ingest (and validate) uploads in worker processes, so an ingest never holds the interpreter lock "
        "the request threads need; default: on under `mrlab serve`, off in a command's own process."))
    rrd_ahead: bool | None = Field(default=None, description=(
        "Export a new upload's `.rrd` once its ingest and validation are done, one at a time in a niced "
        "worker and skipped while other uploads are in flight, so the first viewer finds it cached; "
        "default: on under `mrlab serve`, off in a command's own process."))
    adapter: str = "sim"
    secret_key: str | None = Field(default=None, repr=False, description=(
        "Key that signs short-lived viewer tickets; default a random key kept in data_dir/secret.key. "
        "Set the same value on every host that serves one catalog."))
    session_rt: str = Field(default="affinity,mlock,gc", pattern=r"^(none|((affinity|mlock|gc)(,(affinity|mlock|gc))*))$",
                            description=(
        "What a live session's loop takes besides SCHED_FIFO, when the process may: affinity (a core of its own, "
        "the session's other threads on the rest), mlock (memory locked), gc (the cyclic collector off while the "
        "loop runs); any of them comma-separated, or none."))
    session_heartbeat_timeout_s: float = Field(default=2.0, ge=0, le=60, description=(
        "Live sessions hold after this long without an operator heartbeat unless the request sets its "
        "own heartbeat_timeout_s; 0 turns the default watchdog off."))
    cookie_secure: bool | None = Field(default=None, description=(
        "Mark the browser session cookie Secure: None = when the request came over https "
        "(set true behind a TLS-terminating proxy that forwards plain http)."))
    cookie_max_age_s: int = Field(default=8 * 3600, ge=60, le=30 * 24 * 3600,
                                  description="Lifetime of the browser session cookie (s).")
    cors_origins: str = Field(default="", description=(
        "Comma-separated origins allowed to read over CORS (GET/HEAD, Range), e.g. https://app.foxglove.dev "
        "for Foxglove's web app; empty: no CORS."))
    spec_version: str | None = None
    auto_validate: bool = True
    scheduler: bool = Field(default=False, description="Run the nightly report in the service.")
    scheduler_at: str = Field(default="02:00", pattern=r"^([01]\d|2[0-3]):[0-5]\d$", description="UTC time of the nightly report.")
    nightly_executor: str = Field(
        default="local", pattern=r"^(local|inprocess|dask-local|dask://\S+:\d{1,5})$",
        description="Where nightly validations run: local (process pool), inprocess, dask-local (a Dask "
                    "LocalCluster per run) or dask://host:port (an existing Dask scheduler).")

    @field_validator("port")
    @classmethod
    def _port(cls, v: int) -> int:
        if not 0 < v < 65536:
            raise ValueError(f"port must be 1..65535, got {v}")
        return v

    @field_validator("job_heartbeat_s")
    @classmethod
    def _heartbeat_within_lease(cls, v: float, info: ValidationInfo) -> float:
        # a field validator (not a model one): its error shows this value only, never the other settings' secrets
        lease = info.data.get("job_lease_s")
        if lease is not None and v * 2 > lease:
            raise ValueError(f"job_heartbeat_s ({v:g} s, MRLAB_JOB_HEARTBEAT_S) must be at most half of job_lease_s "
                             f"({lease:g} s, MRLAB_JOB_LEASE_S): a lease must survive one late heartbeat")
        return v

    def ingest_limits(self) -> Limits:
        """The content bounds every parser reads within."""
        return Limits(line_bytes=self.max_line_bytes, header_bytes=self.max_header_bytes, columns=self.max_columns,
                      json_depth=self.max_json_depth, decompressed_bytes=self.max_decompressed_bytes,
                      compression_ratio=self.max_compression_ratio)

    @property
    def catalog_url(self) -> str:
        return self.database_url or default_catalog_url(self.data_dir)

    @property
    def runs_dir(self) -> Path:
        return self.data_dir / "runs"

    @property
    def uploads_dir(self) -> Path:
        return self.data_dir / "uploads"

    @property
    def tmp_dir(self) -> Path:
        return self.data_dir / "tmp"


def get_settings(**overrides: Any) -> Settings:
    """Settings from the environment (and config file), with explicit overrides on top."""
    return Settings(**overrides)
