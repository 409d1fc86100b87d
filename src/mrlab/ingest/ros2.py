"""ROS 2 bags in: a rosbag2 MCAP (CDR messages, `ros2msg` schemas) becomes a run through
the rig profile. A `[columns]` key `"<topic>.<field path>"` names a numeric field of the
topic's messages, its value the mrlab column, as for a CSV column (`slave_q1_m`,
`{ signal = "line1", unit = "kPa" }`). A path steps through sub-messages with `.` and into
arrays with `[i]` or, for arrays beside a `name` list (`sensor_msgs/JointState`), `[joint]`.

Sample times are the messages' `header.stamp`; a topic without a header (`std_msgs/
Float64MultiArray`) or with unset (zero) stamps takes the bag's log times, with a warning.
A needle IMU mapped by its orientation quaternion (`<imu>.orientation.w|x|y|z` -> `imu_qw`
...) also gets the needle angles theta and phi (`sim.fktable.quaternion_angles`: the needle
is the sensor's +z axis; ROS orientation is sensor frame -> fixed frame, the robot base).
Topics the profile does not name are left out (a warning each, unless in `ignore`)."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mrlab.errors import BadUpload, CorruptMcap, clip
from mrlab.ingest.columns import ColumnMap, Profile, resolve
from mrlab.ingest.limits import DEFAULT, Limits
from mrlab.signals import TopicFrame
from mrlab.sim.fktable import quaternion_angles

CDR = "cdr"
_STEP = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[([^\]]+)\])?$")
QUATERNION = ("imu_qw", "imu_qx", "imu_qy", "imu_qz")


def is_ros2(path: Path) -> bool:
    """Whether an MCAP holds ROS 2 messages: the `ros2` profile or a CDR channel."""
    from mcap.reader import make_reader  # deferred: start-up time (issue 19), loads mcap only when used

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        try:
            if reader.get_header().profile == "ros2":
                return True
            summary = reader.get_summary()
        except Exception:  # a damaged file: the MCAP checks name the damage
            return False
    return summary is not None and any(c.message_encoding == CDR for c in summary.channels.values())


@dataclass(frozen=True)
class FieldPath:
    """One mapped field: the profile key, its topic, the steps into the message, the column."""

    key: str
    topic: str
    steps: tuple[tuple[str, str | None], ...]  # (attribute, index or name or None)
    column: ColumnMap


def parse_mapping(profile: Profile | None, *, file: str) -> list[FieldPath]:
    """The profile's ROS keys (those starting with '/') as FieldPaths; BadUpload naming the
    key when its path or its column does not parse."""
    out = []
    for key, canonical in (profile.columns.items() if profile else ()):
        if not key.startswith("/"):
            continue
        topic, dot, rest = key.partition(".")
        steps = []
        for part in rest.split(".") if dot else ():
            m = _STEP.match(part)
            if m is None:
                raise BadUpload(f"bad field path {rest!r}: steps are names with an optional [index] or [joint name]",
                                file=file, column=key)
            steps.append((m.group(1), m.group(2)))
        if not steps:
            raise BadUpload("name a field of the topic: '<topic>.<field>' (e.g. '/joint_states.position[q1]')",
                            file=file, column=key)
        cm = resolve(canonical)
        if cm is None or cm.signal == "time":
            raise BadUpload(f"{canonical!r} is not a signal column (<signal>_<unit>, e.g. slave_q1_m)", file=file,
                            column=key)
        out.append(FieldPath(key, topic, tuple(steps), cm))
    return out


def _value(msg: Any, fp: FieldPath, *, file: str) -> float:
    """The number at `fp` in a decoded message; BadUpload naming topic and field otherwise."""
    obj: Any = msg
    done: list[str] = []
    for attr, index in fp.steps:
        if not hasattr(obj, attr):
            have = ", ".join(getattr(obj, "__slots__", None) or ()) or f"none: a {type(obj).__name__}"
            raise BadUpload(f"topic {fp.topic} has no field {'.'.join(done + [attr])!r} (fields: {clip(have)})",
                            file=file, column=fp.key, field=".".join(done + [attr]))
        parent, obj = obj, getattr(obj, attr)
        done.append(attr)
        if index is None:
            continue
        seq = list(obj) if isinstance(obj, (list, tuple, np.ndarray)) else None
        if seq is None:
            raise BadUpload(f"topic {fp.topic} field {'.'.join(done)!r} is not an array", file=file, column=fp.key,
                            field=".".join(done))
        if index.isdigit():
            i = int(index)
        else:
            names = list(getattr(parent, "name", []) or [])
            if index not in names:
                raise BadUpload(f"topic {fp.topic} has no joint {index!r} (names: {clip(', '.join(map(str, names)))})",
                                file=file, column=fp.key, field=f"{'.'.join(done)}[{index}]")
            i = names.index(index)
        if i >= len(seq):
            raise BadUpload(f"topic {fp.topic} field {'.'.join(done)!r} has {len(seq)} values, no [{index}]",
                            file=file, column=fp.key, field=f"{'.'.join(done)}[{index}]")
        obj = seq[i]
    if isinstance(obj, bool) or not isinstance(obj, (int, float, np.number)):
        raise BadUpload(f"topic {fp.topic} field {'.'.join(done)!r} is not a number ({type(obj).__name__})",
                        file=file, column=fp.key, field=".".join(done))
    return float(obj)


def _stamp_ns(msg: Any) -> int:
    """header.stamp in Unix ns, or 0 when the message has none (or an unset one)."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return 0
    return int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))


@dataclass
class _Topic:
    """What was read of one mapped ROS topic."""

    schema: str
    paths: list[FieldPath]
    has_header: bool = False
    log_ns: list[int] = field(default_factory=list)
    stamp_ns: list[int] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)


def _messages(path: Path, file: str) -> Iterator[tuple[Any, Any, Any]]:
    """(schema, channel, message) of every message, in file order; CorruptMcap if the
    container does not read."""
    from mcap.exceptions import McapError  # deferred: start-up time (issue 19), loads mcap only when used
    from mcap.reader import make_reader  # deferred: start-up time (issue 19), loads mcap only when used

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        try:
            yield from reader.iter_messages(log_time_order=False)
        except (McapError, ValueError, EOFError) as exc:
            raise CorruptMcap(f"the bag does not read: {exc}", file=file) from None


def read_bag(path: Path, profile: Profile | None, *, file: str,
             limits: Limits = DEFAULT) -> tuple[dict[str, TopicFrame], dict[str, str], list[str]]:
    """({mrlab topic: TopicFrame}, extra run metadata, warnings) of a ROS 2 bag mapped by
    `profile`. BadUpload (4xx) names the topic and field of any refusal."""
    from mcap_ros2.decoder import DecoderFactory  # deferred: start-up time (issue 19), loads mcap_ros2 only when used

    paths = parse_mapping(profile, file=file)
    by_topic: dict[str, list[FieldPath]] = {}
    for fp in paths:
        by_topic.setdefault(fp.topic, []).append(fp)
    ignore = profile.ignore if profile else frozenset()
    decoders = DecoderFactory()
    topics: dict[str, _Topic] = {}
    seen: dict[str, tuple[str, str]] = {}  # every topic of the bag: (schema name, encoding)
    budget = limits.decompressed_bytes // 8  # decoded values kept (float64) before the bag is refused
    kept = 0
    for schema, channel, message in _messages(path, file):
        topic = channel.topic
        seen.setdefault(topic, (schema.name if schema else "", channel.message_encoding))
        if topic not in by_topic:
            continue
        t = topics.get(topic)
        if t is None:
            if channel.message_encoding != CDR or schema is None or schema.encoding != "ros2msg":
                raise BadUpload(f"topic {topic} is {channel.message_encoding!r} with schema "
                                f"{getattr(schema, 'encoding', None)!r}; a ROS 2 bag topic is CDR with a ros2msg schema",
                                file=file, column=by_topic[topic][0].key)
            t = topics[topic] = _Topic(schema.name, by_topic[topic])
        try:
            decode = decoders.decoder_for(channel.message_encoding, schema)
            assert decode is not None
            msg = decode(message.data)
        except Exception as exc:  # the CDR decoder raises what its reads hit (struct.error, IndexError...)
            raise BadUpload(f"message {len(t.log_ns) + 1} of topic {topic} ({schema.name}) does not decode as CDR: "
                            f"{type(exc).__name__}: {clip(str(exc))}", file=file, row=len(t.log_ns) + 1,
                            column=topic) from None
        if not t.log_ns:
            t.has_header = hasattr(msg, "header")
        t.log_ns.append(int(message.log_time))
        t.stamp_ns.append(_stamp_ns(msg))
        t.values.append([_value(msg, fp, file=file) for fp in t.paths])
        kept += len(t.paths) + 2
        if kept > budget:
            raise BadUpload(f"the mapped fields of the bag pass {limits.decompressed_bytes} bytes as numbers "
                            "(MRLAB_MAX_DECOMPRESSED_BYTES)", file=file)
    if not topics:
        raise BadUpload(_unmapped(seen, by_topic), file=file, field="profile")
    warnings = [f"topic {tp} ({seen[tp][0] or seen[tp][1]}) is not mapped by the rig profile: not ingested"
                for tp in sorted(seen) if tp not in by_topic and tp not in ignore]
    warnings += [f"the rig profile maps topic {tp}, which the bag does not hold" for tp in sorted(by_topic)
                 if tp not in seen]
    frames, extra = _frames(topics, file, warnings)
    extra.update(format="ros2", clock_epoch_ns="0", time_absolute="true")
    return frames, extra, warnings


def _unmapped(seen: dict[str, tuple[str, str]], by_topic: dict[str, list[FieldPath]]) -> str:
    listing = "; ".join(f"{tp} ({name or enc})" for tp, (name, enc) in sorted(seen.items())) or "none"
    why = "no rig profile maps a topic of this ROS 2 bag" if not by_topic else \
        f"the rig profile maps {', '.join(sorted(by_topic))}, none of which holds a message"
    return (f"{why}: send a profile whose [columns] map '<topic>.<field>' to mrlab columns, e.g. "
            f"\"/joint_states.position[slave_q1]\" = \"slave_q1_m\". The bag's topics: {clip(listing)}")


def _frames(topics: dict[str, _Topic], file: str, warnings: list[str]) -> tuple[dict[str, TopicFrame], dict[str, str]]:
    """Per mrlab topic, one frame from the one ROS topic that maps it, sorted by time."""
    owner: dict[str, str] = {}
    frames: dict[str, TopicFrame] = {}
    extra: dict[str, str] = {}
    for ros_topic, t in sorted(topics.items()):
        stamps = np.asarray(t.stamp_ns, dtype=np.int64)
        if (stamps > 0).all():
            t_ns, source = stamps, "header.stamp"
        else:
            t_ns, source = np.asarray(t.log_ns, dtype=np.int64), "log_time"
            why = "has no header" if not t.has_header else \
                f"has {int((stamps <= 0).sum())} of {len(stamps)} header stamps unset"
            warnings.append(f"topic {ros_topic} ({t.schema}) {why}: its sample times are the bag's log times")
        extra[f"ros2_time:{ros_topic}"] = source
        order = np.argsort(t_ns, kind="stable")
        t_ns = t_ns[order]
        values = np.asarray(t.values, dtype=np.float64)[order]
        dup = np.flatnonzero(np.diff(t_ns) == 0)
        if dup.size:
            raise BadUpload(f"topic {ros_topic}: two messages share the {source} {int(t_ns[dup[0]])} ns", file=file,
                            row=int(order[dup[0] + 1]) + 1, column=ros_topic)
        bad = ~np.isfinite(values)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise BadUpload(f"topic {ros_topic} message {int(order[i]) + 1}: {t.paths[j].key} is {values[i, j]}",
                            file=file, row=int(order[i]) + 1, column=t.paths[j].key, field=t.paths[j].key)
        for j, fp in enumerate(t.paths):
            cm = fp.column
            assert cm.topic is not None and cm.field is not None
            if owner.setdefault(cm.topic, ros_topic) != ros_topic:
                raise BadUpload(f"{cm.topic} is mapped from {owner[cm.topic]} and from {ros_topic}: the fields of one "
                                "mrlab topic come from one ROS topic (one time base)", file=file, column=fp.key)
            frame = frames.setdefault(cm.topic, TopicFrame(t_ns, {}))
            if cm.field in frame.columns:
                raise BadUpload(f"signal {cm.signal!r} is mapped twice", file=file, column=fp.key)
            frame.columns[cm.field] = values[:, j] * cm.factor if cm.factor != 1.0 else values[:, j]
    warnings += _add_needle_angles(frames)
    return frames, extra


def _add_needle_angles(frames: dict[str, TopicFrame]) -> list[str]:
    """theta and phi of the needle from its mapped orientation quaternion, when the profile
    maps the quaternion but not the angles (convention: module docstring); warnings."""

    cms = [cm for name in QUATERNION if (cm := resolve(name)) is not None]
    if len(cms) != 4 or cms[0].topic not in frames:
        return []
    frame = frames[cms[0].topic]
    if not all(c.field in frame.columns for c in cms):
        return []
    w, x, y, z = (frame.columns[c.field] for c in cms)  # type: ignore[index]
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    if not (norm > 0).all():
        return [f"{cms[0].topic}: {int((norm <= 0).sum())} orientation quaternions are zero (no estimate): "
                "the needle angles are not derived"]
    theta, phi = quaternion_angles(w / norm, x / norm, y / norm, z / norm)
    for name, values in (("imu_theta", theta), ("imu_phi", phi)):
        cm = resolve(f"{name}_rad")
        if cm is not None and cm.field is not None and cm.field not in frame.columns:
            frame.columns[cm.field] = np.asarray(values, dtype=np.float64)
    return []
