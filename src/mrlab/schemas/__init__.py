"""Channel schemas: Protobuf messages from `schemas/`, the topic registry and fixed layouts."""

from mrlab.schemas.registry import (
    Field,
    Registry,
    TopicSpec,
    registry,
)

__all__ = ["Field", "Registry", "TopicSpec", "registry"]
