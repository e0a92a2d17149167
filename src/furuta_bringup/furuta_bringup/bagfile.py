"""rosbag2 bags (MCAP, CDR) written crash-safe, and read back (no rclpy).

Writing. A bag is written with ``rosbags`` as a series of short segments:
every ``segment_s`` of message time (and at least every ``segment_s`` of wall
time) the open segment is closed, which makes it a complete MCAP file, and
the bag's ``metadata.yaml`` is rewritten atomically to list every closed
segment. A recorder killed with SIGKILL therefore leaves a valid bag that
``rosbags``, the ``mcap`` library and ``ros2 bag`` read as it is, holding
everything but the open segment. A clean close merges the segments into one
file.

Reading. :func:`read_bag` gives each topic's messages, deserialised, with
their receive times; anything wrong with the bag raises :class:`BagError`
with a one-line reason.
"""
from __future__ import annotations

import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

import yaml
from ruamel.yaml import YAML

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_BAG_VERSION = 9
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class BagError(Exception):
    """A bag is missing, truncated, corrupt or lacks what is asked; one-line reason."""


def _yaml() -> YAML:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    return yaml


@dataclass
class SegmentedBagWriter:
    """Writes a bag as closed segments (see module docstring).

    Parameters
    ----------
    path : Path
        The bag directory; must not exist.
    topics : mapping
        Topic name -> message type (``sensor_msgs/msg/JointState``).
    custom_data : mapping, optional
        Strings stored in the bag's metadata (what made it).
    segment_s : float
        Largest span of one segment, s of message time and of wall time.
    """

    path: Path
    topics: Mapping[str, str]
    custom_data: Mapping[str, str] = field(default_factory=dict)
    segment_s: float = 1.0

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is never overwritten")
        self.path.mkdir(parents=True)
        self._parts = self.path / ".segments"
        self._parts.mkdir()
        self._closed: list[dict] = []       # metadata of closed segments
        self._writer: Optional[Writer] = None
        self._connections: dict[str, Any] = {}
        self._segment_start_ns: Optional[int] = None
        self._segment_wall = time.monotonic()
        self.counts: dict[str, int] = {t: 0 for t in self.topics}
        self._write_metadata()

    # ------------------------------------------------------------- writing
    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Store one serialised (CDR) message received at ``timestamp_ns``."""
        if self._writer is None:
            self._open_segment(timestamp_ns)
        elif (timestamp_ns - self._segment_start_ns >= self.segment_s * 1e9
              or time.monotonic() - self._segment_wall >= self.segment_s):
            self.rotate()
            self._open_segment(timestamp_ns)
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def write_idle(self) -> None:
        """Close the open segment if it is older than ``segment_s`` of wall time."""
        if self._writer is not None and time.monotonic() - self._segment_wall >= self.segment_s:
            self.rotate()

    def rotate(self) -> None:
        """Close the open segment (if any) and list it in metadata.yaml."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close()
        name = f"segment_{len(self._closed):05d}"
        seg_dir = self._parts / name
        meta = _yaml().load((seg_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        file_name = f"{self.path.name}_{len(self._closed):05d}.mcap"
        (seg_dir / meta["relative_file_paths"][0]).replace(self.path / file_name)
        shutil.rmtree(seg_dir)
        meta["relative_file_paths"] = [file_name]
        for entry in meta["files"]:
            entry["path"] = file_name
        self._closed.append(meta)
        self._write_metadata()

    def close(self, *, merge: bool = True) -> None:
        """Close the last segment; merge all segments into one file if ``merge``."""
        self.rotate()
        if merge and len(self._closed) > 1:
            self._merge()
        shutil.rmtree(self._parts, ignore_errors=True)

    def _open_segment(self, timestamp_ns: int) -> None:
        seg_dir = self._parts / f"segment_{len(self._closed):05d}"
        writer = Writer(seg_dir, version=_BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        writer.open()
        self._connections = {topic: writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                             for topic, msgtype in self.topics.items()}
        self._writer = writer
        self._segment_start_ns = timestamp_ns
        self._segment_wall = time.monotonic()

    def _write_metadata(self) -> None:
        """metadata.yaml for every closed segment, replaced atomically."""
        metas = self._closed
        topics: dict[str, dict] = {}
        for meta in metas:
            for entry in meta["topics_with_message_count"]:
                name = entry["topic_metadata"]["name"]
                if name in topics:
                    topics[name]["message_count"] += entry["message_count"]
                else:
                    topics[name] = {"topic_metadata": dict(entry["topic_metadata"]),
                                    "message_count": entry["message_count"]}
        files = [f for meta in metas for f in meta["files"]]
        starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in files]
        ends = [f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
                for f in files]
        info = {
            "version": _BAG_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [f["path"] for f in files],
            "duration": {"nanoseconds": (max(ends) - min(starts)) if files else 0},
            "starting_time": {"nanoseconds_since_epoch": min(starts) if files else 0},
            "message_count": sum(f["message_count"] for f in files),
            "topics_with_message_count": list(topics.values()),
            "compression_format": "",
            "compression_mode": "",
            "files": files,
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": "jazzy",
        }
        tmp = self.path / "metadata.yaml.tmp"
        # PyYAML's C dumper: this runs at every segment, on the recording's path.
        tmp.write_text(yaml.dump({"rosbag2_bagfile_information": info}, Dumper=_DUMPER,
                                 default_flow_style=False, sort_keys=False))
        tmp.replace(self.path / "metadata.yaml")

    def _merge(self) -> None:
        """Rewrite the closed segments as one MCAP file (the bag stays valid throughout)."""
        merged_dir = self._parts / "merged"
        with Reader(self.path) as reader:
            writer = Writer(merged_dir, version=_BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, value)
            writer.open()
            conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                     for c in reader.connections}
            for conn, timestamp, data in reader.messages():
                writer.write(conns[conn.topic], timestamp, data)
            writer.close()
        old = [self.path / f for meta in self._closed for f in meta["relative_file_paths"]]
        meta = _yaml().load((merged_dir / "metadata.yaml").read_text())
        info = meta["rosbag2_bagfile_information"]
        file_name = f"{self.path.name}_0.mcap"
        (merged_dir / info["relative_file_paths"][0]).replace(self.path / (file_name + ".tmp"))
        info["relative_file_paths"] = [file_name]
        info["files"][0]["path"] = file_name
        info["ros_distro"] = "jazzy"
        for path in old:
            path.unlink()
        (self.path / (file_name + ".tmp")).replace(self.path / file_name)
        tmp = self.path / "metadata.yaml.tmp"
        with tmp.open("w") as stream:
            _yaml().dump(meta, stream)
        tmp.replace(self.path / "metadata.yaml")
        self._closed = [info]


@dataclass
class BagContents:
    """Deserialised messages of a bag, by topic: lists of (receive time ns, message)."""

    path: Path
    messages: dict[str, list[tuple[int, Any]]]
    types: dict[str, str]
    custom_data: dict[str, str]
    counts: dict[str, int]

    def require(self, *topics: str) -> None:
        """Raise :class:`BagError` unless every topic has messages."""
        missing = [t for t in topics if not self.messages.get(t)]
        if missing:
            raise BagError(f"{self.path}: no messages on {', '.join(missing)}")


@contextmanager
def _open_reader(path: Path):
    """A rosbags Reader on ``path``; every failure becomes a one-line :class:`BagError`."""
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        with Reader(path) as reader:
            yield reader
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several kinds for a damaged bag
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise BagError(f"{path}: unreadable bag ({type(exc).__name__}: {reason})") from None


def read_bag(path: Path | str, topics: Optional[Iterable[str]] = None) -> BagContents:
    """Read a rosbag2 bag (MCAP or sqlite3) with rosbags; :class:`BagError` if unusable."""
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    messages: dict[str, list[tuple[int, Any]]] = {}
    with _open_reader(path) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        types = {c.topic: c.msgtype for c in conns}
        custom = _custom_data(path)
        for conn, timestamp, data in reader.messages(connections=conns):
            msg = TYPESTORE.deserialize_cdr(data, conn.msgtype)
            messages.setdefault(conn.topic, []).append((timestamp, msg))
    counts = {t: len(v) for t, v in messages.items()}
    return BagContents(path=path, messages=messages, types=types, custom_data=custom,
                       counts=counts)


def _custom_data(path: Path) -> dict[str, str]:
    try:
        info = _yaml().load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception:
        return {}
    return dict(info.get("custom_data") or {})


def read_raw(path: Path | str, topics: Optional[Iterable[str]] = None
             ) -> tuple[list[tuple[str, str, int, bytes]], dict[str, str]]:
    """(topic, type, receive time ns, CDR bytes) in time order, and the topic types."""
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    with _open_reader(path) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        rows = [(c.topic, c.msgtype, t, bytes(d))
                for c, t, d in reader.messages(connections=conns)]
        types = {c.topic: c.msgtype for c in conns}
    return rows, types


def bag_info(path: Path | str) -> dict:
    """Topics with types and counts, duration, start, files and custom data keys."""
    path = Path(path)
    with _open_reader(path) as reader:
        topics = {c.topic: {"type": c.msgtype, "count": c.msgcount} for c in reader.connections}
        info = {"path": str(path), "duration_s": reader.duration * 1e-9,
                "start_time_s": reader.start_time * 1e-9,
                "message_count": reader.message_count, "topics": topics}
    info["files"] = sorted(p.name for p in path.glob("*.mcap")) + sorted(
        p.name for p in path.glob("*.db3"))
    info["custom_data"] = sorted(_custom_data(path))
    return info
