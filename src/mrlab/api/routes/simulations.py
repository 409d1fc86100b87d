"""POST /api/v1/simulations: run a protocol on the simulator and store it as a run."""

from __future__ import annotations

from fastapi import APIRouter, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field, model_validator
from starlette.concurrency import run_in_threadpool

from mrlab.api.bodies import IngestOut, RunOut
from mrlab.api.deps import ServicesDep
from mrlab.api.ratelimit import TOO_MANY, UploadSlot
from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.errors import InvalidRequest
from mrlab.protocols import PROTOCOLS
from mrlab.store.catalog.runs import get_run
from mrlab.units import FT_M

router = APIRouter(prefix="/api/v1/simulations", tags=["simulations"])


class SimulationIn(BaseModel):
    protocol: str = Field(description="Protocol name, e.g. staircase, chirp, virtual_fixture")
    tubing_length_m: float | None = Field(default=None, gt=0, lt=100, description=(
        "Water line length, m (default: the protocol's bench line, the one its published figures were measured on)"))
    tubing_length_ft: float | None = Field(default=None, gt=0, lt=330, description="Water line length, ft")
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    rate_hz: float = Field(default=DEFAULT_RATE_HZ, ge=50, le=10000)
    rig: str = Field(default="sim", min_length=1, max_length=128)
    tags: list[str] = Field(default_factory=list)

    @model_validator(mode="after")
    def _length(self) -> SimulationIn:
        if self.tubing_length_m is None and self.tubing_length_ft is not None:
            self.tubing_length_m = self.tubing_length_ft * FT_M
        return self


@router.post("", status_code=status.HTTP_201_CREATED, response_model=IngestOut, responses=TOO_MANY)
async def simulate(body: SimulationIn, services: ServicesDep, _: UploadSlot) -> JSONResponse:

    names = [p.name for p in PROTOCOLS]
    if body.protocol not in names:
        raise InvalidRequest(f"unknown protocol {body.protocol!r}; protocols: {', '.join(names)}", field="protocol")
    sim = await run_in_threadpool(services.simulate, body.protocol, tubing_length_m=body.tubing_length_m,
                                  seed=body.seed, rate_hz=body.rate_hz, rig=body.rig, tags=body.tags)
    with services.catalog.session() as s:
        out = RunOut.of(get_run(s, sim.run_id))
    # the shape of every reply that creates a run (POST /runs too): {run, created, warnings}
    reply = IngestOut(run=out, created=True, warnings=list(sim.warnings)).model_dump(mode="json")
    return JSONResponse(reply, status_code=201, headers={"Location": f"/api/v1/runs/{sim.run_id}"})
