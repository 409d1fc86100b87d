"""The service layer: what a request or a command does with the core and the store
(ingest, validation, simulated runs, session cataloguing, durable jobs, recovery, mending),
wired once per process by `Services` (container.py). REST (`api/`) and the CLI both go
through it, so both take the same code path; it knows no HTTP."""

from mrlab.services.container import INGEST_ATTEMPTS, Services

__all__ = ["INGEST_ATTEMPTS", "Services"]
