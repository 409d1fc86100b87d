"""Which exceptions mean a component is down (not a bug, not bad input): database
connection and availability errors for the catalog, botocore/boto3 transport and service
errors for the store. The API turns them into 503 problems naming the component."""

from __future__ import annotations

from collections.abc import Iterator

from mrlab.errors import CatalogUnavailable, StoreUnavailable, Unavailable, clip

# S3 error codes that say "the service, not the request": retry later
_S3_RETRYABLE = {"ServiceUnavailable", "SlowDown", "InternalError", "RequestTimeout", "RequestTimeTooSkewed",
                 "503", "500", "502", "504"}


def _chain(exc: BaseException) -> Iterator[BaseException]:
    """`exc` and the exceptions it was raised from (causes, contexts), each once."""
    seen = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        yield cur
        cur = cur.__cause__ or cur.__context__


def catalog_outage(exc: BaseException) -> CatalogUnavailable | None:
    """A CatalogUnavailable for a database connection/availability error, else None."""
    from sqlalchemy.exc import (  # deferred: start-up time (issue 19), loads sqlalchemy only when used
        DBAPIError,
        InterfaceError,
        OperationalError,
    )

    for e in _chain(exc):
        if isinstance(e, (OperationalError, InterfaceError)) or (isinstance(e, DBAPIError) and e.connection_invalidated):
            first = str(getattr(e, "orig", None) or e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            return CatalogUnavailable(clip(f"{type(e).__name__}: {first}"))
    return None


def store_outage(exc: BaseException) -> StoreUnavailable | None:
    """A StoreUnavailable for an S3 transport error or a retryable S3 service error, else None."""
    try:
        from boto3.exceptions import S3TransferFailedError, S3UploadFailedError  # deferred: optional extra s3 (boto3)
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)
    except ImportError:  # pragma: no cover - boto3 is a dependency of the S3 store only
        return None
    for e in _chain(exc):
        if isinstance(e, StoreUnavailable):
            return e
        if isinstance(e, (BotoCoreError, S3UploadFailedError, S3TransferFailedError)):
            return StoreUnavailable(clip(f"{type(e).__name__}: {e}"))
        if isinstance(e, ClientError):
            err = e.response.get("Error", {})
            status = str(e.response.get("ResponseMetadata", {}).get("HTTPStatusCode", ""))
            if err.get("Code") in _S3_RETRYABLE or status.startswith("5"):
                return StoreUnavailable(clip(f"S3 {err.get('Code')}: {err.get('Message', '')}"))
    return None


def outage(exc: BaseException) -> Unavailable | None:
    """The component outage `exc` stands for, if any (catalog first, then store)."""
    for e in _chain(exc):
        if isinstance(e, Unavailable):
            return e
    return catalog_outage(exc) or store_outage(exc)
