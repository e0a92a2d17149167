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
with a one-line reason. One exception: an MCAP bag with a file cut short
(a power cut, a full disk: no footer, "File end magic is invalid." to
rosbags) gives every message that is whole up to the cut, in the order
rosbags gives a whole bag, with a one-line warning per cut file (on stderr,
and in ``BagContents.truncated``/``warnings`` and ``bag_info``'s
``truncated``/``warnings``); see "cut MCAP files" below. Only a bag of
which no message at all is readable (cut inside its header) is an error.
"""
from __future__ import annotations

import shutil
import struct
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from io import BytesIO
from pathlib import Path, PurePath
from typing import Any, Callable, Iterable, Mapping, Optional

import yaml
from ruamel.yaml import YAML

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from furuta_common.console import progress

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


@dataclass(frozen=True)
class Truncation:
    """One file of a bag that ends early (a power cut, a full disk) and what was kept of it.

    ``readable_bytes`` is where the last top-level record read whole ends:
    the cut is in the record after it (``where`` says which; the whole
    messages of a cut chunk are read too).
    ``messages`` is how many messages (every topic) were kept from the file,
    ``listed`` how many ``metadata.yaml`` lists for it (``None`` if it does
    not say; it is never trusted, only reported).
    """

    file: str
    size: int
    readable_bytes: int
    where: str
    messages: int
    listed: Optional[int]
    first_time_ns: Optional[int]
    last_time_ns: Optional[int]

    @property
    def lost(self) -> Optional[int]:
        """Messages lost by the cut, if metadata.yaml says how many the file had."""
        return None if self.listed is None else max(self.listed - self.messages, 0)

    def warning(self, bag: Path, bag_start_ns: Optional[int]) -> str:
        """The one-line warning for this file of ``bag``."""
        text = f"{bag}: {self.file} is cut at byte {self.size} ({self.where}): "
        if not self.messages:
            text += "no message of it is readable"
        else:
            text += f"{self.messages} messages read"
            if bag_start_ns is not None and self.last_time_ns is not None:
                text += f", to {(self.last_time_ns - bag_start_ns) * 1e-9:.3f} s into the bag"
        if self.listed is not None:
            text += (f"; metadata.yaml lists {self.listed}, {self.lost} lost" if self.lost
                     else "; none lost")
        return text


@dataclass
class BagContents:
    """Deserialised messages of a bag, by topic: lists of (receive time ns, message).

    ``truncated`` lists the bag's files that are cut short (empty for a whole
    bag) and ``warnings`` the one-line warning for each (which
    :func:`read_bag` also passes to its ``warn``, stderr by default).
    """

    path: Path
    messages: dict[str, list[tuple[int, Any]]]
    types: dict[str, str]
    custom_data: dict[str, str]
    counts: dict[str, int]
    truncated: list[Truncation] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def require(self, *topics: str) -> None:
        """Raise :class:`BagError` unless every topic has messages."""
        missing = [t for t in topics if not self.messages.get(t)]
        if missing:
            raise BagError(f"{self.path}: no messages on {', '.join(missing)}")


_warned: set[str] = set()


def _progress_warning(text: str) -> None:
    """``furuta: warning: TEXT`` on stderr, once per process (a verb may read a bag twice)."""
    if text in _warned:
        return
    _warned.add(text)
    progress(f"furuta: warning: {text}")


#: How a cut bag's warnings are reported unless the caller says otherwise.
Warn = Callable[[str], None]
WARN_STDERR: Warn = _progress_warning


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
        raise _unreadable(path, exc) from None


def _unreadable(path: Path, exc: BaseException) -> BagError:
    reason = " ".join(str(exc).split()) or type(exc).__name__
    return BagError(f"{path}: unreadable bag ({type(exc).__name__}: {reason})")


def read_bag(path: Path | str, topics: Optional[Iterable[str]] = None, *,
             warn: Optional[Warn] = WARN_STDERR) -> BagContents:
    """Read a rosbag2 bag (MCAP or sqlite3) with rosbags; :class:`BagError` if unusable.

    An MCAP bag with a file cut short (see :func:`_salvage`) gives what it
    holds up to the cut, with one warning line per cut file passed to
    ``warn`` (default: stderr; ``None``: silent) and kept in the result.
    """
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    salvaged = _salvage(path, wanted)
    if salvaged is not None:
        rows, types, cuts, warnings = salvaged
        messages: dict[str, list[tuple[int, Any]]] = {}
        try:
            for topic, msgtype, timestamp, data in rows:
                messages.setdefault(topic, []).append(
                    (timestamp, TYPESTORE.deserialize_cdr(data, msgtype)))
        except Exception as exc:  # as the rosbags path: an unknown type, a bad message
            raise _unreadable(path, exc) from None
        _report(warnings, warn)
        return BagContents(path=path, messages=messages, types=types,
                           custom_data=_custom_data(path),
                           counts={t: len(v) for t, v in messages.items()},
                           truncated=cuts, warnings=warnings)
    messages = {}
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


def _report(warnings: list[str], warn: Optional[Warn]) -> None:
    if warn is not None:
        for line in warnings:
            warn(line)


def _custom_data(path: Path) -> dict[str, str]:
    try:
        info = _yaml().load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception:
        return {}
    return dict(info.get("custom_data") or {})


def read_raw(path: Path | str, topics: Optional[Iterable[str]] = None, *,
             warn: Optional[Warn] = WARN_STDERR
             ) -> tuple[list[tuple[str, str, int, bytes]], dict[str, str]]:
    """(topic, type, receive time ns, CDR bytes) in time order, and the topic types.

    A cut MCAP bag gives what it holds up to the cut, as :func:`read_bag`.
    """
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    salvaged = _salvage(path, wanted)
    if salvaged is not None:
        rows, types, _, warnings = salvaged
        _report(warnings, warn)
        return rows, types
    with _open_reader(path) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        rows = [(c.topic, c.msgtype, t, bytes(d))
                for c, t, d in reader.messages(connections=conns)]
        types = {c.topic: c.msgtype for c in conns}
    return rows, types


def bag_info(path: Path | str, *, warn: Optional[Warn] = WARN_STDERR) -> dict:
    """Topics with types and counts, duration, start, files and custom data keys.

    For a whole bag the counts are metadata.yaml's; for a cut MCAP bag they
    are the messages actually read, and ``truncated`` (one dict per cut
    file, :class:`Truncation`'s fields plus ``lost``) and ``warnings`` say
    where each file is cut and what metadata.yaml claimed.
    """
    path = Path(path)
    salvaged = _salvage(path, None)
    if salvaged is not None:
        rows, types, cuts, warnings = salvaged
        counts = {t: 0 for t in types}
        for topic, *_ in rows:
            counts[topic] += 1
        times = [t for _, _, t, _ in rows]
        start, end = (min(times), max(times)) if times else (0, -1)
        info = {"path": str(path), "duration_s": (end - start + 1) * 1e-9 if times else 0.0,
                "start_time_s": start * 1e-9 if times else 0.0,
                "message_count": len(rows),
                "topics": {t: {"type": m, "count": counts[t]} for t, m in types.items()}}
        _report(warnings, warn)
    else:
        cuts, warnings = [], []
        with _open_reader(path) as reader:
            topics = {c.topic: {"type": c.msgtype, "count": c.msgcount}
                      for c in reader.connections}
            info = {"path": str(path), "duration_s": reader.duration * 1e-9,
                    "start_time_s": reader.start_time * 1e-9,
                    "message_count": reader.message_count, "topics": topics}
    info["files"] = sorted(p.name for p in path.glob("*.mcap")) + sorted(
        p.name for p in path.glob("*.db3"))
    info["custom_data"] = sorted(_custom_data(path))
    info["truncated"] = [{**asdict(c), "lost": c.lost} for c in cuts]
    info["warnings"] = list(warnings)
    return info


# ------------------------------------------------------------- cut MCAP files
#
# A file whose end is lost (power cut, full disk, a copy stopped half way)
# has no footer and no summary, and rosbags refuses it whole ("File end
# magic is invalid."). Such a file is read instead front to back with the
# mcap library's non-seeking StreamReader, record by record, up to the
# first record that is not whole. rosbags' Writer (and so this project's
# recorder) stores the messages in chunks of a little over 1 MiB, not
# compressed unless asked; the chunk the cut falls in is parsed as far as
# its bytes go (through a streaming zstd or lz4 decompressor if it is
# compressed), so a cut loses only the messages whose record it splits or
# that come after it. What metadata.yaml says about the counts is never
# used for the reading: it still lists everything the writer meant to
# write.

_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_PREFIX = b"\x02\x14\x00\x00\x00\x00\x00\x00\x00"   # opcode 0x02, length 20


@dataclass
class _Layout:
    """What metadata.yaml says the reading needs: files, topics, compression."""

    files: list[str]
    listed: dict[str, Optional[int]]     # file -> message count metadata.yaml lists
    types: dict[str, str]                # topic -> message type
    message_compression: bool            # compression_mode "message": each message zstd


def _layout(path: Path) -> Optional[_Layout]:
    """The MCAP bag's layout if it can be salvaged, else None (rosbags then decides)."""
    try:
        info = _yaml().load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        if info["storage_identifier"] != "mcap":
            return None                      # sqlite3: rosbags' own reading, as before
        mode = str(info.get("compression_mode") or "").lower()
        if mode not in ("", "none", "message"):
            return None                      # a whole-file zstd bag: not salvaged
        files = [PurePath(p).name for p in info["relative_file_paths"]]
        listed: dict[str, Optional[int]] = {f: None for f in files}
        for entry in info.get("files") or []:
            name = PurePath(entry["path"]).name
            if name in listed:
                listed[name] = int(entry["message_count"])
        if len(files) == 1 and listed[files[0]] is None and "message_count" in info:
            listed[files[0]] = int(info["message_count"])
        types = {e["topic_metadata"]["name"]: e["topic_metadata"]["type"]
                 for e in info["topics_with_message_count"]}
    except Exception:
        return None
    return _Layout(files=files, listed=listed, types=types,
                   message_compression=mode == "message")


def _is_whole(file: Path) -> bool:
    """True unless the file lacks the footer and end magic (a cut file); True if absent."""
    try:
        with file.open("rb") as stream:
            size = stream.seek(0, 2)
            if size < 8 + 37:
                return False
            stream.seek(size - 37)
            tail = stream.read(37)
    except FileNotFoundError:
        return True                          # rosbags names the missing file
    return tail[-8:] == _MAGIC and tail[:9] == _FOOTER_PREFIX


def _salvage(path: Path, wanted: Optional[set[str]]):
    """Rows, types, cuts and warnings of a cut MCAP bag; None for any other bag.

    None (the bag is read by rosbags as before) unless the bag is MCAP, its
    metadata.yaml is readable and at least one listed file is cut. Every
    listed file is then read with :func:`_scan_mcap`, in the listed order,
    each file's messages in time order (as rosbags gives them).

    Raises
    ------
    BagError
        No message at all is readable (a file cut inside its header, say),
        or a file is not MCAP at all.
    """
    if not path.is_dir():
        return None
    layout = _layout(path)
    if layout is None or all(_is_whole(path / f) for f in layout.files):
        return None
    try:
        return _salvage_files(path, layout, wanted)
    except BagError:
        raise
    except Exception as exc:         # damage beyond a cut: one line, as the rosbags path
        raise _unreadable(path, exc) from None


def _salvage_files(path: Path, layout: _Layout, wanted: Optional[set[str]]):
    rows: list[tuple[str, str, int, bytes]] = []
    cuts: list[Truncation] = []
    types = {t: m for t, m in layout.types.items() if wanted is None or t in wanted}
    total, start = 0, None
    for name in layout.files:
        file = path / name
        if not file.exists():
            raise BagError(f"{path}: unreadable bag (listed file {name} is missing)")
        found, cut = _scan_mcap(file, layout.types, layout.listed.get(name),
                                check=not layout.message_compression)
        if layout.message_compression:
            found = [(t, topic, _zstd_decompress(d)) for t, topic, d in found]
        found.sort(key=lambda m: m[0])       # stable: rosbags' order within a file
        total += len(found)
        if found:
            start = found[0][0] if start is None else min(start, found[0][0])
        rows.extend((topic, layout.types[topic], t, d) for t, topic, d in found
                    if topic in types)
        if cut is not None:
            cuts.append(cut)
    if not total:
        where = "; ".join(f"{c.file} is cut at byte {c.size}, {c.where}" for c in cuts)
        raise BagError(f"{path}: unreadable bag ({where}; no message is readable)")
    return rows, types, cuts, [c.warning(path, start) for c in cuts]


def _zstd_decompress(data: bytes) -> bytes:
    try:
        from compression import zstd         # Python >= 3.14, as rosbags
    except ImportError:
        from backports import zstd
    return zstd.decompress(data)


def _scan_mcap(file: Path, types: Mapping[str, str], listed: Optional[int], *,
               check: bool = True
               ) -> tuple[list[tuple[int, str, bytes]], Optional[Truncation]]:
    """(log time, topic, data) of every whole message of ``file`` in file order, and its cut.

    The cut is None when the file is whole (footer and end magic read).
    Only messages of channels whose topic and schema match metadata.yaml's
    (topic, type) are kept, as rosbags does. ``check``: the messages of a
    cut chunk must deserialise (a whole-looking record past the point the
    data reached the disk is not kept).
    """
    from mcap.exceptions import InvalidMagic
    from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
    from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

    size = file.stat().st_size
    schemas: dict[int, str] = {}
    topics: dict[int, Optional[str]] = {}     # channel id -> topic kept (None: not kept)
    found: list[tuple[int, str, bytes]] = []

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            ok = (types.get(record.topic) == schemas.get(record.schema_id)
                  and record.message_encoding == "cdr")
            topics[record.id] = record.topic if ok else None
        elif isinstance(record, Message):
            topic = topics.get(record.channel_id)
            if topic is not None:
                found.append((record.log_time, topic, bytes(record.data)))

    good_end = 0                 # where the last record read whole ends
    header = summary = footer = False
    crc_failed = False
    with file.open("rb") as whole:
        # Zeros at the end that take in a 512-byte boundary are blocks that
        # never reached the disk (a power cut can leave a file's length but
        # not its last blocks): the file is read as cut where they start, so
        # no message is taken half zeros. (Once in about 512 / n cuts, a record
        # that really ends in n zero bytes and is cut right after is lost.)
        end = _data_end(whole, size)
        whole.seek(0)
        stream = _Prefix(whole, end)
        # record_size_limit: a length beyond the file's end is a cut record.
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=size)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except CRCValidationError:
                        crc_failed = True
                        raise
                    for r in inner:
                        take(r)
                elif isinstance(record, Header):
                    header = True
                elif isinstance(record, DataEnd):
                    summary = True
                elif isinstance(record, Footer):
                    footer = True
                elif not summary:
                    take(record)     # schemas, channels and messages outside chunks
                good_end = stream.tell()
            # The footer's end magic was read: the file is whole.
            return found, None
        except InvalidMagic:
            if good_end == 0 and not _MAGIC.startswith(_head(file, 8)):
                raise BagError(f"{file.parent}: unreadable bag ({file.name} is not an "
                               "MCAP file)") from None
        except Exception:        # EndOfFile, struct.error, CRC mismatch...: the cut
            pass
        stream.seek(good_end)
        rest = stream.read()
    zeros = f"; zeros from byte {end}" if end < size else ""
    if crc_failed:
        where = f"the chunk at byte {good_end} fails its CRC check: it and the rest are lost"
    elif not header:
        where = "inside its MCAP header"
    elif footer:
        where = "inside the footer's end magic (every message is whole)"
    elif summary:
        where = "in the summary section after the data (every message is whole)"
    elif rest[:1] == b"\x06":
        where = _partial_chunk(rest, good_end, take, found, types if check else None)
    elif not rest:
        where = f"right after a whole record ending at byte {good_end}"
    else:
        where = f"inside the {_record_name(rest[0])} record at byte {good_end}"
    times = [t for t, _, _ in found]
    return found, Truncation(file=file.name, size=size, readable_bytes=good_end,
                             where=where + zeros,
                             messages=len(found), listed=listed,
                             first_time_ns=min(times) if times else None,
                             last_time_ns=max(times) if times else None)


class _Prefix:
    """The first ``end`` bytes of a binary file, read front to back (as StreamReader does)."""

    def __init__(self, stream, end: int) -> None:
        self._stream, self._end = stream, end

    def read(self, n: int = -1) -> bytes:
        left = max(self._end - self._stream.tell(), 0)
        return self._stream.read(left if n is None or n < 0 else min(n, left))

    def tell(self) -> int:
        return self._stream.tell()

    def seek(self, offset: int) -> int:
        return self._stream.seek(offset)


def _data_end(stream, size: int, block: int = 1 << 16, sector: int = 512) -> int:
    """Where the file's trailing zero bytes start if they take in a ``sector`` boundary.

    ``size`` if the file does not end in zeros or its last zeros lie within
    one sector (the end of a record, most likely).
    """
    end = size
    while end > 0:
        start = max(end - block, 0)
        stream.seek(start)
        kept = len(stream.read(end - start).rstrip(b"\0"))
        if kept:
            end = start + kept
            break
        end = start
    boundary = -(-end // sector) * sector
    return end if boundary < size else size


def _record_name(opcode: int) -> str:
    from mcap.opcode import Opcode
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown (opcode {opcode:#04x})"


def _head(file: Path, n: int) -> bytes:
    with file.open("rb") as stream:
        return stream.read(n)


def _partial_chunk(rest: bytes, offset: int, take, found: list,
                   types: Optional[Mapping[str, str]]) -> str:
    """Take the whole records of the cut chunk record ``rest`` (at byte ``offset``); where.

    ``types``: topic -> type to check that each message deserialises (None: no check).
    """
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Message, Schema
    before = len(found)
    compression = ""
    try:
        # opcode, record length, start and end time, uncompressed size and CRC,
        # compression (a string), the records' length, the records.
        clen = struct.unpack_from("<QQQQII", rest, 1)[5]
        pos = 1 + 8 + 28 + 4
        compression = rest[pos:pos + clen].decode()
        (data_length,) = struct.unpack_from("<Q", rest, pos + clen)
        data = rest[pos + clen + 8:pos + clen + 8 + data_length]
    except (struct.error, UnicodeDecodeError):
        return f"inside the header of a chunk starting at byte {offset}"
    if compression:
        data = _decompress_prefix(data, compression)
        if data is None:
            return (f"inside a {compression} chunk starting at byte {offset} "
                    "(no decompressor for it: the chunk is lost)")
    pos = 0
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        end = pos + 9 + length
        if opcode == 0 or end > len(data):
            break            # the cut (or zeros where the data never reached the disk)
        body = ReadDataStream(BytesIO(data[pos + 9:end]))
        try:
            if opcode == Opcode.SCHEMA:
                take(Schema.read(body))
            elif opcode == Opcode.CHANNEL:
                take(Channel.read(body))
            elif opcode == Opcode.MESSAGE:
                n = len(found)
                take(Message.read(body, length))
                if len(found) > n and types is not None and not _decodes(found[-1], types):
                    found.pop()
                    break        # a whole-looking record that is not a message: damage
        except Exception:
            break
        pos = end
    kind = f"{compression} chunk" if compression else "chunk"
    whole = len(found) - before
    return (f"inside the {kind} at byte {offset}; "
            + (f"its first {whole} messages are whole" if whole else "none of it is readable"))


def _decodes(message: tuple[int, str, bytes], types: Mapping[str, str]) -> bool:
    """Whether a message of the cut chunk deserialises (True if its type is unknown here)."""
    _, topic, data = message
    try:
        TYPESTORE.types[types[topic]]
    except KeyError:
        return True
    try:
        TYPESTORE.deserialize_cdr(data, types[topic])
    except Exception:
        return False
    return True


def _decompress_prefix(data: bytes, compression: str) -> Optional[bytes]:
    """As much of a cut zstd or lz4 chunk as its whole blocks give; None if unsupported."""
    try:
        if compression == "zstd":
            import zstandard
            decoder = zstandard.ZstdDecompressor().decompressobj()
        elif compression == "lz4":
            import lz4.frame
            decoder = lz4.frame.LZ4FrameDecompressor()
        else:
            return None
    except ImportError:
        return None
    out = []
    step = 1 << 16
    for k in range(0, len(data), step):   # in pieces: damage late keeps what came before
        try:
            out.append(decoder.decompress(data[k:k + step]))
        except Exception:
            break
    return b"".join(out)
