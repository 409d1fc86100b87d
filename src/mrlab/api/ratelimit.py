"""Per-token admission for the heavy writes (uploads, simulations): at most `concurrency`
in flight and a token bucket of `rate_per_minute`; past either, 429 with Retry-After, so
one upload token cannot take the service's CPU, memory or disk from everyone else."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Request

from mrlab.api.deps import get_token
from mrlab.errors import TooManyRequests
from mrlab.store.catalog.tables import Token
from mrlab.store.catalog.tokens import require

BURST_S = 10.0  # a token may start this many seconds' worth of its rate at once
BUSY_RETRY_S = 1.0  # what a client told "too many in flight" waits before trying again


@dataclass
class _Bucket:
    tokens: float
    at_s: float
    in_flight: int = 0


class TokenLimiter:
    """Concurrency and rate per key (a token id); thread-safe, clock injectable for tests."""

    def __init__(self, concurrency: int, rate_per_minute: float, *, clock: Callable[[], float] = time.monotonic) -> None:
        if concurrency < 1 or not rate_per_minute > 0:
            raise ValueError(f"concurrency must be >= 1 and rate_per_minute > 0, got {concurrency}, {rate_per_minute}")
        self.concurrency = concurrency
        self.rate_per_s = rate_per_minute / 60.0
        self.burst = max(float(concurrency), rate_per_minute * BURST_S / 60.0)  # a full bucket: BURST_S of the rate
        self._clock = clock
        self._lock = threading.Lock()
        self._buckets: dict[str, _Bucket] = {}

    def acquire(self, key: str) -> None:
        """Admit one request of `key`, or raise TooManyRequests saying when to retry."""
        with self._lock:
            now = self._clock()
            b = self._buckets.get(key)
            if b is None:
                b = self._buckets[key] = _Bucket(self.burst, now)
            b.tokens = min(self.burst, b.tokens + (now - b.at_s) * self.rate_per_s)
            b.at_s = now
            if b.in_flight >= self.concurrency:
                raise TooManyRequests(f"this token already has {b.in_flight} uploads in flight, the most allowed "
                                      "(MRLAB_UPLOAD_CONCURRENCY_PER_TOKEN)", retry_after_s=BUSY_RETRY_S,
                                      limit="concurrency")
            if b.tokens < 1.0:
                wait = (1.0 - b.tokens) / self.rate_per_s
                raise TooManyRequests(f"this token started more than {self.rate_per_s * 60:g} uploads a minute "
                                      "(MRLAB_UPLOAD_RATE_PER_MINUTE)", retry_after_s=wait, limit="rate")
            b.tokens -= 1.0
            b.in_flight += 1

    def release(self, key: str) -> None:
        with self._lock:
            b = self._buckets[key]
            b.in_flight -= 1
            if b.in_flight == 0 and b.tokens >= self.burst:
                del self._buckets[key]  # idle and full: forget it (the table stays small)


def retry_after_header(retry_after_s: float) -> str:
    """Retry-After in whole seconds (RFC 9110), at least 1."""
    return str(max(1, math.ceil(retry_after_s)))


TOO_MANY: dict[int | str, dict[str, Any]] = {429: {"description": "This token has too many uploads in flight or started too many a minute; "
                                 "retry after the Retry-After header's seconds",
                  "headers": {"Retry-After": {"schema": {"type": "integer"}, "description": "Seconds to wait"}},
                  "content": {"application/problem+json": {}}}}


def limiter_for(settings) -> TokenLimiter:
    """The app's limiter, from Settings (create_app keeps one on app.state)."""
    return TokenLimiter(settings.upload_concurrency_per_token, settings.upload_rate_per_minute)


def limiter_of(request: Request) -> TokenLimiter:
    return request.app.state.upload_limiter


async def upload_slot(request: Request, token: Annotated[Token, Depends(get_token)]) -> AsyncIterator[Token]:
    """An upload-scope token admitted by its limiter, held for the whole request."""
    require(token, "upload")
    limiter = limiter_of(request)
    limiter.acquire(token.id)
    try:
        yield token
    finally:
        limiter.release(token.id)


UploadSlot = Annotated[Token, Depends(upload_slot)]
