"""The service layer: what a request or a command does with the core and the store
(ingest, validation, simulated runs, session cataloguing, durable jobs, recovery, mending),
wired once per process by `Services` (container.py). REST (`api/`) and the CLI both go
through it, so both take the same code path; it knows no HTTP."""

from typing import TYPE_CHECKING

from mrlab.lazy import exports

# lazy (mrlab.lazy): `mrlab.services.jobs` (a job's stored error) must not wire the service
__getattr__, __dir__ = exports(__name__, {"Services": "container", "INGEST_ATTEMPTS": "container"})

if TYPE_CHECKING:
    from mrlab.services.container import INGEST_ATTEMPTS, Services

__all__ = ["INGEST_ATTEMPTS", "Services"]
