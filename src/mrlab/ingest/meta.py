"""Run metadata given with an upload (multipart fields or CLI flags), validated at the
edge. `RunMeta` is derived from the one definition in `mrlab.runmeta`: its fields are the
stored input fields; aliases (`tubing_length_ft`, `clock_epoch`) are converted on entry."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from mrlab.runmeta import INPUTS, as_text, parse_meta


class _RunMetaBase(BaseModel):
    """What a rig says about a log, canonical (SI, stored keys only)."""

    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _parse(cls, data: Any) -> Any:
        if isinstance(data, dict):
            return parse_meta(data)  # MetaFieldError (a ValueError) names the field
        return data

    def as_metadata(self) -> dict[str, str]:
        """String map for the MCAP metadata record `mrlab.run` (absent fields left out)."""
        return as_text({k: v for k, v in self.model_dump().items()})

    def sent(self) -> dict[str, Any]:
        """The fields that were given (typed), for comparing with a stored run."""
        return {k: v for k, v in self.model_dump().items() if v is not None and v != []}


def _field(f) -> tuple[Any, Any]:
    if f.type is list:
        return list[str], Field(default_factory=list, description=f.help())
    if f.required:
        return f.type, Field(description=f.help())
    return f.type | None, Field(default=None, description=f.help())


RunMeta = create_model(  # type: ignore[call-overload]
    "RunMeta",
    __base__=_RunMetaBase,
    __module__=__name__,
    **{f.key: _field(f) for f in INPUTS if f.alias_of is None},
)
RunMeta.__doc__ = "What a rig says about a log: fields of `mrlab.runmeta.INPUTS`, SI, aliases converted."
