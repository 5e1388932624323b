"""Write and read MCAP recordings of Foxglove well-known messages (JSON encoding).

Log times come from the data's own time axis (seconds from the recording's
start), never from the wall clock, so that the same data gives the same bytes.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from schemas.foxglove import SCHEMAS, schema_bytes


def nanoseconds(t: float) -> int:
    """MCAP log time from seconds on the data's own axis (negative times clamp to 0)."""
    return int(round(max(float(t), 0.0) * 1e9))


def stamp(t: float) -> dict:
    """Foxglove time from seconds (≥ 0)."""
    ns = nanoseconds(t)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def stamp_json(t: float) -> str:
    """``stamp(t)`` as JSON text."""
    ns = nanoseconds(t)
    return f'{{"sec":{ns // 1_000_000_000},"nsec":{ns % 1_000_000_000}}}'


_quoted = functools.lru_cache(maxsize=4096)(json.dumps)  # frame names recur in every message
_TRANSFORM_BODY = '"translation":{"x":%.6f,"y":%.6f,"z":%.6f},"rotation":{"x":%.7f,"y":%.7f,"z":%.7f,"w":%.7f}}'


def frame_transforms_json(t: float, parent: str, children: list[str], poses) -> str:
    """A foxglove.FrameTransforms message as JSON text, formatted directly (the fast path for a stream of
    many frames): ``poses`` is one (x, y, z, qx, qy, qz, qw) per child, positions written to the
    micrometre and rotations to 1e-7."""
    head = f'{{"timestamp":{stamp_json(t)},"parent_frame_id":{_quoted(parent)},"child_frame_id":'
    return '{"transforms":[' + ",".join(head + _quoted(child) + "," + _TRANSFORM_BODY % tuple(p)
                                        for child, p in zip(children, poses)) + "]}"


def joint_states_json(t: float, names: list[str], positions, velocities, efforts) -> str:
    """A foxglove.JointStates message as JSON text, formatted directly: positions to 1e-6 rad, velocities
    to 1e-5 rad/s, efforts to 1e-4 Nm."""
    joint = '{"name":%s,"position":%.6f,"velocity":%.5f,"effort":%.4f}'
    return (f'{{"timestamp":{stamp_json(t)},"joints":['
            + ",".join(joint % (_quoted(n), p, v, e) for n, p, v, e in zip(names, positions, velocities, efforts))
            + "]}")


def vec3(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def quat_wxyz(q) -> dict:
    """Foxglove orientation from a w,x,y,z quaternion."""
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def pose(position=(0, 0, 0), quat=(1, 0, 0, 0)) -> dict:
    return {"position": vec3(position), "orientation": quat_wxyz(quat)}


def color(r, g, b, a=1.0) -> dict:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def frame_transform(t: float, parent: str, child: str, position, quat_wxyz_) -> dict:
    return {"timestamp": stamp(t), "parent_frame_id": parent, "child_frame_id": child,
            "translation": vec3(position), "rotation": quat_wxyz(quat_wxyz_)}


class FoxgloveMcapWriter:
    """A small MCAP writer: one channel per topic, each with a Foxglove schema.

    Use as a context manager; ``write(topic, schema_name, t, message)``.
    """

    def __init__(self, path: Path, *, metadata: dict | None = None):
        self._fh = open(path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="mcplan")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        if metadata:
            self._writer.add_metadata("mcplan", {k: json.dumps(v, sort_keys=True, default=str)
                                                 for k, v in metadata.items()})

    def _channel(self, topic: str, schema_name: str) -> int:
        if topic not in self._channels:
            if schema_name not in SCHEMAS:
                raise KeyError(f"no JSON schema for {schema_name}")
            if schema_name not in self._schemas:
                self._schemas[schema_name] = self._writer.register_schema(
                    name=schema_name, encoding="jsonschema", data=schema_bytes(schema_name))
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schemas[schema_name])
        return self._channels[topic]

    def write(self, topic: str, schema_name: str, t: float, message: dict) -> None:
        self.write_json_text(topic, schema_name, t, json.dumps(message, separators=(",", ":"),
                                                               default=_json_default))

    def write_json_text(self, topic: str, schema_name: str, t: float, text: str) -> None:
        """A message already formatted as JSON text (fast path for long per-frame streams)."""
        channel = self._channel(topic, schema_name)
        ns = nanoseconds(t)
        self._writer.add_message(channel_id=channel, log_time=ns, publish_time=ns, data=text.encode(),
                                 sequence=self._sequence)
        self._sequence += 1

    def close(self) -> None:
        if self._fh is not None:
            self._writer.finish()
            self._fh.close()
            self._fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def summarize_mcap(path: Path) -> dict:
    """Topics, schema names, message counts and time range of an MCAP file."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("MCAP file has no summary section")
        schemas = {sid: s.name for sid, s in summary.schemas.items()}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        topics = {ch.topic: {"schema": schemas.get(ch.schema_id, ""), "messages": int(counts.get(cid, 0))}
                  for cid, ch in summary.channels.items()}
        stats = summary.statistics
        return {"topics": topics,
                "message_count": int(stats.message_count) if stats else None,
                "start_s": stats.message_start_time / 1e9 if stats else None,
                "end_s": stats.message_end_time / 1e9 if stats else None}


def read_messages(path: Path, topic: str | None = None):
    """Yield (topic, log_time_s, decoded JSON message)."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(topics=[topic] if topic else None):
            yield channel.topic, message.log_time / 1e9, json.loads(message.data)
