"""The channel registry: message classes, topic specs, units and fixed record layouts.

Built from the compiled FileDescriptorSet (`schemas/mrlab.binpb`) and `schemas/topics.toml`.
A field's SI unit is its name suffix (`q1_m` -> m); fields with no unit suffix are
dimensionless ("1"). A message whose fields are all fixed-width scalars (double, fixed32,
fixed64, ...) has a fixed record layout, so whole columns encode and decode with numpy.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor

from mrlab.schemas.paths import COMPILED, TOPICS

UNIT_SUFFIXES = ("m", "pa", "n", "rad", "s", "pct", "hz", "m_s")

# protobuf scalar type -> (wire type, numpy dtype) for fixed-width fields
_FIXED = {
    FieldDescriptor.TYPE_DOUBLE: (1, "<f8"),
    FieldDescriptor.TYPE_FIXED64: (1, "<u8"),
    FieldDescriptor.TYPE_SFIXED64: (1, "<i8"),
    FieldDescriptor.TYPE_FLOAT: (5, "<f4"),
    FieldDescriptor.TYPE_FIXED32: (5, "<u4"),
    FieldDescriptor.TYPE_SFIXED32: (5, "<i4"),
}


def split_unit(name: str) -> tuple[str, str]:
    """('q1_m' -> ('q1', 'm')); a name with no unit suffix is dimensionless."""
    for suffix in sorted(UNIT_SUFFIXES, key=len, reverse=True):
        if name.endswith("_" + suffix):
            return name[: -len(suffix) - 1], suffix
    return name, "1"


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


@dataclass(frozen=True)
class Field:
    """One message field: proto name, number, SI unit and the quantity it measures."""

    name: str
    number: int
    type: int
    unit: str
    quantity: str

    @property
    def fixed(self) -> bool:
        return self.type in _FIXED


@dataclass(frozen=True)
class TopicSpec:
    """A registered topic: its message, column prefix, fields and (maybe) fixed layout."""

    topic: str
    message: str
    prefix: str | None
    fields: tuple[Field, ...]
    record_dtype: np.dtype | None = field(default=None, compare=False)

    @property
    def fixed(self) -> bool:
        """True when every message on this topic has the same byte layout."""
        return self.record_dtype is not None

    @property
    def record_size(self) -> int:
        assert self.record_dtype is not None
        return self.record_dtype.itemsize

    def signal(self, f: Field) -> str:
        """Flat column name of a field, without unit: prefix + quantity (e.g. slave_q1)."""
        return f"{self.prefix or ''}{f.quantity}"

    def signals(self) -> dict[str, Field]:
        return {self.signal(f): f for f in self.fields}

    def encode_columns(self, columns: dict[str, np.ndarray], n: int) -> np.ndarray:
        """Encode N messages at once into an (N, record_size) uint8 array.

        `columns` maps field names to arrays of length N (SI units); missing fields are
        written as 0. Every field is written, zero or not (decoders accept this).
        """
        if self.record_dtype is None:
            raise TypeError(f"{self.topic}: {self.message} has no fixed layout")
        rec = np.empty(n, dtype=self.record_dtype)
        for f in self.fields:
            rec[f"tag{f.number}"] = _FIXED_TAG[(f.number, _FIXED[f.type][0])]
            col = columns.get(f.name)
            rec[f.name] = 0 if col is None else col
        return rec.view(np.uint8).reshape(n, self.record_size)

    def decode_fixed(self, data: np.ndarray) -> dict[str, np.ndarray] | None:
        """Decode an (N, record_size) uint8 array; None if any record is not this layout."""
        if self.record_dtype is None or data.ndim != 2 or data.shape[1] != self.record_size:
            return None
        rec = np.ascontiguousarray(data).view(self.record_dtype).reshape(-1)
        for f in self.fields:
            if not np.all(rec[f"tag{f.number}"] == _FIXED_TAG[(f.number, _FIXED[f.type][0])]):
                return None
        return {f.name: rec[f.name].copy() for f in self.fields}


class _TagTable(dict):
    def __missing__(self, key: tuple[int, int]) -> np.ndarray:
        number, wire = key
        tag = np.frombuffer(_varint((number << 3) | wire), dtype=np.uint8)
        self[key] = tag
        return tag


_FIXED_TAG = _TagTable()


def _record_dtype(fields: tuple[Field, ...]) -> np.dtype | None:
    if not fields or not all(f.type in _FIXED for f in fields):
        return None
    parts = []
    for f in sorted(fields, key=lambda f: f.number):
        wire, dt = _FIXED[f.type]
        tag_len = len(_varint((f.number << 3) | wire))
        parts.append((f"tag{f.number}", "u1", (tag_len,)) if tag_len > 1 else (f"tag{f.number}", "u1"))
        parts.append((f.name, dt))
    return np.dtype(parts)  # packed: numpy structured dtypes are unaligned by default


class Registry:
    """All channel schemas: message classes, schema bytes for MCAP, topics and signals."""

    def __init__(self, compiled: bytes, topics_toml: str) -> None:
        self.descriptor_set = descriptor_pb2.FileDescriptorSet.FromString(compiled)
        self.pool = descriptor_pool.DescriptorPool()
        self._files = {f.name: f for f in self.descriptor_set.file}
        added: set[str] = set()

        def add_file(name: str) -> None:  # dependencies first
            if name in added:
                return
            added.add(name)
            for dep in self._files[name].dependency:
                add_file(dep)
            self.pool.Add(self._files[name])

        for f in self.descriptor_set.file:
            add_file(f.name)
        self.topics: dict[str, TopicSpec] = {}
        self.signals: dict[str, tuple[TopicSpec, Field]] = {}
        for entry in tomllib.loads(topics_toml)["topic"]:
            spec = self._topic_spec(entry)
            self.topics[spec.topic] = spec
            if spec.prefix is None:
                continue
            for name, f in spec.signals().items():
                if name in self.signals:
                    other = self.signals[name][0].topic
                    raise ValueError(f"signal {name!r} is on both {other} and {spec.topic}")
                self.signals[name] = (spec, f)

    def _topic_spec(self, entry: dict) -> TopicSpec:
        desc = self.pool.FindMessageTypeByName(entry["message"])
        fields = []
        for fd in desc.fields:
            quantity, unit = split_unit(fd.name)
            fields.append(Field(fd.name, fd.number, fd.type, unit, quantity))
        fields_t = tuple(fields)
        return TopicSpec(
            topic=entry["topic"],
            message=entry["message"],
            prefix=entry.get("prefix"),
            fields=fields_t,
            record_dtype=_record_dtype(fields_t),
        )

    def message_class(self, full_name: str) -> type:
        """The generated Python class of a message (built at run time, no protoc)."""
        return message_factory.GetMessageClass(self.pool.FindMessageTypeByName(full_name))

    def schema_data(self, full_name: str) -> bytes:
        """FileDescriptorSet (the file and its imports) for an MCAP protobuf schema record."""
        desc = self.pool.FindMessageTypeByName(full_name)
        out = descriptor_pb2.FileDescriptorSet()
        seen: set[str] = set()

        def add(name: str) -> None:
            if name in seen:
                return
            seen.add(name)
            fdp = self._files[name]
            for dep in fdp.dependency:
                add(dep)
            out.file.append(fdp)

        add(desc.file.name)
        return out.SerializeToString(deterministic=True)

    def spec(self, topic: str) -> TopicSpec:
        return self.topics[topic]


@functools.cache
def registry(compiled: Path = COMPILED, topics: Path = TOPICS) -> Registry:
    """The project's registry, loaded once from `schemas/`."""
    return Registry(compiled.read_bytes(), topics.read_text())
