"""The channel registry: message classes, topic specs, units and fixed record layouts.

Built from the compiled FileDescriptorSet (`schemas/mrlab.binpb`), the official Foxglove
schemas (`foxglove-schemas-protobuf`, for the `foxglove.*` messages) and `schemas/topics.toml`.
A field's SI unit is its name suffix (`q1_m` -> m); fields with no unit suffix are
dimensionless ("1"). A message whose fields are all fixed-width scalars (double, fixed32,
fixed64, ...) has a fixed record layout per set of fields present (sample fields are
proto3 `optional`: one a log never recorded is left out), so whole columns encode and
decode with numpy.
"""

from __future__ import annotations

import functools
import importlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from mrlab.schemas.paths import COMPILED, TOPICS
from mrlab.units import SI_UNITS

# field-name unit suffixes: the SI units but the dimensionless "1", longest first ("m_s" before "s")
UNIT_SUFFIXES = tuple(sorted(SI_UNITS - {"1"}, key=lambda u: (-len(u), u)))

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
    for suffix in UNIT_SUFFIXES:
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
        """Size of a record carrying every field."""
        assert self.record_dtype is not None
        return self.record_dtype.itemsize

    def signal(self, f: Field) -> str:
        """Flat column name of a field, without unit: prefix + quantity (e.g. slave_q1)."""
        return f"{self.prefix or ''}{f.quantity}"

    def signals(self) -> dict[str, Field]:
        return {self.signal(f): f for f in self.fields}

    def present(self, names) -> tuple[Field, ...]:
        """The fields named in `names` (a frame's columns), in field-number order."""
        names = set(names)
        return tuple(f for f in sorted(self.fields, key=lambda f: f.number) if f.name in names)

    def layout(self, names) -> np.dtype:
        """Fixed record layout of a message carrying only the fields in `names` (the
        fields a log recorded; the others are absent, not 0, as proto3 `optional`)."""
        if self.record_dtype is None:
            raise TypeError(f"{self.topic}: {self.message} has no fixed layout")
        fields = self.present(names)
        key = (self.message, tuple(f.number for f in fields))
        dt = _LAYOUTS.get(key)
        if dt is None:
            made = _record_dtype(fields, allow_empty=True)
            assert made is not None  # every field of a fixed-layout message is fixed-width
            dt = _LAYOUTS[key] = made
        return dt

    def encode_columns(self, columns: dict[str, np.ndarray], n: int) -> np.ndarray:
        """Encode N messages at once into an (N, record size) uint8 array.

        `columns` maps field names to arrays of length N (SI units). Only the fields in
        `columns` are written, each in every message (0 included: explicit presence);
        fields not given are absent from the messages."""
        dt = self.layout(columns)
        if dt.itemsize == 0:
            return np.empty((n, 0), dtype=np.uint8)
        rec = np.empty(n, dtype=dt)
        self.encode_into(rec, columns)
        return rec.view(np.uint8).reshape(n, dt.itemsize)

    def encode_into(self, rec: np.ndarray, columns: dict[str, np.ndarray], *, tags: bool = True) -> None:
        """Write the messages of `columns` into `rec`, an array (or a field view) of
        `layout(columns)` records: each field's value, and its tag unless `tags=False`
        (already there, e.g. from a template row)."""
        for f in self.present(columns):
            if tags:
                rec[f"tag{f.number}"] = _FIXED_TAG[(f.number, _FIXED[f.type][0])]
            rec[f.name] = columns[f.name]

    def fields_of(self, record: bytes | np.ndarray) -> tuple[Field, ...] | None:
        """The fields one fixed-layout record carries, read from its tags (field-number
        order as this writer writes them); None if it is not such a record."""
        by_number = {f.number: f for f in self.fields}
        buf = bytes(record)
        pos, last, out = 0, 0, []
        while pos < len(buf):
            tag, shift = 0, 0
            while True:
                if pos >= len(buf) or shift > 28:
                    return None
                b = buf[pos]
                pos += 1
                tag |= (b & 0x7F) << shift
                shift += 7
                if not b & 0x80:
                    break
            f = by_number.get(tag >> 3)
            if f is None or f.number <= last or f.type not in _FIXED or _FIXED[f.type][0] != (tag & 7):
                return None
            pos += 8 if _FIXED[f.type][0] == 1 else 4
            last = f.number
            out.append(f)
        return tuple(out) if pos == len(buf) else None

    def decode_fixed(self, data: np.ndarray) -> dict[str, np.ndarray] | None:
        """Decode an (N, record size) uint8 array of records that all carry the same
        fields (those of the first record); a field absent from them has no column (no
        records: every field, empty). None if any record is not that layout."""
        if self.record_dtype is None or data.ndim != 2:
            return None
        if data.shape[0] == 0:
            return {f.name: np.empty(0, dtype=self.record_dtype[f.name]) for f in self.fields}
        fields = self.fields_of(data[0])
        if fields is None:
            return None
        dt = self.layout(f.name for f in fields)
        if data.shape[1] != dt.itemsize:
            return None
        if not fields:
            return {}
        rec = np.ascontiguousarray(data).view(dt).reshape(-1)
        for f in fields:
            if not np.all(rec[f"tag{f.number}"] == _FIXED_TAG[(f.number, _FIXED[f.type][0])]):
                return None
        return {f.name: rec[f.name].copy() for f in fields}


class _TagTable(dict):
    def __missing__(self, key: tuple[int, int]) -> np.ndarray:
        number, wire = key
        tag = np.frombuffer(_varint((number << 3) | wire), dtype=np.uint8)
        self[key] = tag
        return tag


_FIXED_TAG = _TagTable()


_LAYOUTS: dict[tuple[str, tuple[int, ...]], np.dtype] = {}


def _record_dtype(fields: tuple[Field, ...], allow_empty: bool = False) -> np.dtype | None:
    if (not fields and not allow_empty) or not all(f.type in _FIXED for f in fields):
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
        self._add_foxglove(topics_toml, add_file)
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

    def _add_foxglove(self, topics_toml: str, add_file) -> None:
        """The `foxglove.*` messages topics.toml names, from the official package
        (foxglove-schemas-protobuf), with the files they import, into this pool."""
        wanted = {e["message"] for e in tomllib.loads(topics_toml)["topic"] if e["message"].startswith("foxglove.")}
        for name in sorted(wanted):
            mod = importlib.import_module(f"foxglove_schemas_protobuf.{name.split('.', 1)[1]}_pb2")
            stack = [mod.DESCRIPTOR]
            while stack:
                fd = stack.pop()
                if fd.name in self._files:
                    continue
                proto = descriptor_pb2.FileDescriptorProto()
                fd.CopyToProto(proto)
                self._files[fd.name] = proto
                stack.extend(fd.dependencies)
            add_file(mod.DESCRIPTOR.name)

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

    def message_class(self, full_name: str) -> type[Message]:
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
