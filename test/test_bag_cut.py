"""A bag whose .mcap is cut short (a power cut, a full disk) gives what it holds up to the cut.

The bags are written with the project's writer (:class:`SegmentedBagWriter`,
as the recorder does) or, for compressed chunks, with rosbags' Writer, then
their .mcap is cut at several points: inside the MCAP header, at 50 %, at
and just after a chunk boundary, inside a compressed chunk, in the summary,
at 99 %. Each cut bag is checked against what was written: every message
read is one that was written, with the same topic, receive time and bytes,
in the written order, and none is missing up to the cut. How many must be
read is computed from the uncut file by walking its records here (not with
the code under test): at least the messages of the chunks wholly before
the cut, at most those that start before it; for uncompressed chunks
(rosbags' default) exactly the messages whose record ends before the cut.
The uncut bag reads exactly as before, and the old code is shown failing
on the cut bag ("File end magic is invalid.").
"""
import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from furuta_bag import bagfile
from furuta_bag.bagfile import (TYPESTORE, BagError, SegmentedBagWriter, bag_info,
                                    read_bag, read_raw)

JS = "/furuta/joint_states"
CMD = "/furuta/command"
TOPICS = {JS: "sensor_msgs/msg/JointState", CMD: "std_msgs/msg/Float64MultiArray"}
#: The last commit of bagfile.py before cut bags were read (the old code).
OLD_BAGFILE = ("d49b24976f942bc47b179e37c50ccec0ecf96512",
               "src/furuta_bringup/furuta_bringup/bagfile.py")
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------- helpers
def written_rows(n: int, h: float = 0.005) -> list[tuple[str, int, bytes]]:
    """(topic, receive time ns, CDR) of a run: a state, then its command 2 ms later."""
    T = TYPESTORE.types
    rows = []
    for k in range(n):
        ns = 1_000_000_000 + int(round(k * h * 1e9))
        t = k * h
        js = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                frame_id=""),
            name=["pendulum", "arm"],
            position=np.array([0.01 * np.sin(1.7 * t) + 1e-7 * k, 0.02 * np.sin(0.8 * t)]),
            velocity=np.array([0.017 * np.cos(1.7 * t), 0.016 * np.cos(0.8 * t)]),
            effort=np.array([], dtype=np.float64))
        cmd = T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
            data=np.array([0.05 * np.sin(0.37 * t) + 1e-6 * k, ns * 1e-9]))
        rows.append((JS, ns + 500_000, bytes(TYPESTORE.serialize_cdr(js, js.__msgtype__))))
        rows.append((CMD, ns + 2_000_000, bytes(TYPESTORE.serialize_cdr(cmd, cmd.__msgtype__))))
    return rows


def write_project_bag(path: Path, rows, *, segment_s: float = 1e6, merge: bool = True) -> Path:
    """The rows through the recorder's writer (one segment unless ``segment_s`` is short)."""
    writer = SegmentedBagWriter(path, TOPICS, custom_data={"scenario": "cut-test"},
                                segment_s=segment_s)
    for topic, ns, data in rows:
        writer.write(topic, ns, data)
    writer.close(merge=merge)
    return path


def write_zstd_bag(path: Path, rows) -> Path:
    """The rows with rosbags' Writer, chunks zstd-compressed (``ros2 bag record`` style)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conns = {t: writer.add_connection(t, m, typestore=TYPESTORE) for t, m in TOPICS.items()}
    for topic, ns, data in rows:
        writer.write(conns[topic], ns, data)
    writer.close()
    return path


def only_mcap(bag: Path) -> Path:
    (file,) = sorted(bag.glob("*.mcap"))
    return file


def cut_copy(bag: Path, dest: Path, at: int, file: str | None = None, zeros: bool = False
             ) -> Path:
    """A copy of ``bag`` whose .mcap (or ``file``) ends at byte ``at`` (or is zeros from it)."""
    shutil.copytree(bag, dest)
    target = dest / file if file else only_mcap(dest)
    with open(target, "r+b") as stream:
        if zeros:
            size = stream.seek(0, 2)
            stream.seek(at)
            stream.write(b"\0" * (size - at))
        else:
            stream.truncate(at)
    return dest


def walk(file: Path) -> dict:
    """The uncut file's layout, walked here byte by byte (independent of bagfile.py).

    ``chunks``: (start, end, compression, [(start, end) of each message
    record in the file, or None for a compressed chunk], message count);
    ``data_end``: where the DataEnd record starts (the summary follows it).
    """
    import zstandard
    raw = file.read_bytes()
    assert raw[:8] == b"\x89MCAP0\r\n" and raw[-8:] == b"\x89MCAP0\r\n"
    pos, chunks, data_end = 8, [], None
    while pos < len(raw) - 8:
        opcode, length = struct.unpack_from("<BQ", raw, pos)
        body = pos + 9
        if opcode == 0x06:                                 # chunk
            clen = struct.unpack_from("<I", raw, body + 28)[0]
            compression = raw[body + 32:body + 32 + clen].decode()
            (dlen,) = struct.unpack_from("<Q", raw, body + 32 + clen)
            dstart = body + 32 + clen + 8
            data = raw[dstart:dstart + dlen]
            if compression:
                data = zstandard.ZstdDecompressor().decompress(
                    data, max_output_size=struct.unpack_from("<Q", raw, body + 16)[0])
            records, count, p = [], 0, 0
            while p < len(data):
                op, ln = struct.unpack_from("<BQ", data, p)
                if op == 0x05:
                    count += 1
                    records.append((dstart + p, dstart + p + 9 + ln))
                p += 9 + ln
            chunks.append((pos, body + length, compression,
                           None if compression else records, count))
        elif opcode == 0x0F and data_end is None:          # data end
            data_end = pos
        pos = body + length
    return {"size": len(raw), "chunks": chunks, "data_end": data_end,
            "messages": sum(c[4] for c in chunks)}


def data_end(file: Path, at: int) -> int:
    """Where bagfile.py reads a file cut at ``at`` as ending: trailing zeros that take in
    a 512-byte boundary are blocks that never reached the disk (README)."""
    z = len(file.read_bytes()[:at].rstrip(b"\0"))
    return z if -(-z // 512) * 512 < at else at


def bounds(layout: dict, cut: int) -> tuple[int, int, int | None]:
    """(lower, upper, exact) messages readable from a file cut at byte ``cut``.

    lower: the messages of the chunks that end at or before the cut;
    upper: those of every chunk that starts before it (for an uncompressed
    chunk: the message records that start before it); exact (uncompressed
    chunks only): the message records that end at or before the cut.
    """
    lower = upper = exact = 0
    for start, end, compression, records, count in layout["chunks"]:
        if end <= cut:
            lower += count
            upper += count
            exact += count
        elif start < cut:
            if records is None:
                upper += count
                exact = None
            else:
                upper += sum(1 for s, _ in records if s < cut)
                if exact is not None:
                    exact += sum(1 for _, e in records if e <= cut)
    return lower, upper, exact


def check_prefix(bag: Path, rows) -> tuple[int, list[str]]:
    """Assert that the cut bag gives a prefix of ``rows``, identical, in order; (n, warnings)."""
    warnings: list[str] = []
    raw, types = read_raw(bag, warn=warnings.append)
    assert types == TOPICS
    n = len(raw)
    assert raw == [(topic, TOPICS[topic], ns, data) for topic, ns, data in rows[:n]]
    contents = read_bag(bag, warn=warnings.append)
    for topic in TOPICS:
        want = [(ns, data) for tp, ns, data in rows[:n] if tp == topic]
        got = contents.messages.get(topic, [])
        assert [ns for ns, _ in got] == [ns for ns, _ in want]
        assert [bytes(TYPESTORE.serialize_cdr(m, TOPICS[topic])) for _, m in got] == \
            [data for _, data in want]
        assert contents.counts.get(topic, 0) == len(want)
    assert sum(contents.counts.values()) == n
    assert contents.types == TOPICS
    assert contents.custom_data == {"scenario": "cut-test"} or not contents.custom_data
    assert len(contents.truncated) == 1 and contents.warnings == warnings[-1:]
    # one line per reading (read_raw, read_bag), the same line
    assert len(warnings) == 2 and warnings[0] == warnings[1] and "\n" not in warnings[0]
    return n, warnings


def furuta(*args):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


# -------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """A 12000-sample (24000-message) bag in one segment: three 1 MiB chunks."""
    rows = written_rows(12000)
    bag = write_project_bag(tmp_path_factory.mktemp("big") / "run", rows)
    layout = walk(only_mcap(bag))
    assert len(layout["chunks"]) >= 3 and layout["messages"] == len(rows)
    assert {c[2] for c in layout["chunks"]} == {""}       # rosbags: not compressed
    return bag, rows, layout


@pytest.fixture(scope="module")
def merged(tmp_path_factory):
    """A recorder-like bag: 1 s segments merged at the clean stop (2400 samples, 12 s)."""
    rows = written_rows(2400)
    bag = write_project_bag(tmp_path_factory.mktemp("merged") / "run", rows, segment_s=1.0)
    assert len(list(bag.glob("*.mcap"))) == 1
    return bag, rows, walk(only_mcap(bag))


# ------------------------------------------------------------ 1. the old code
def test_the_old_code_cannot_read_a_bag_cut_at_half(merged, tmp_path):
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    bag, rows, layout = merged
    cut = cut_copy(bag, tmp_path / "cut", layout["size"] // 2)
    # What read_bag used to do: rosbags' Reader on the directory.
    with pytest.raises(ReaderError, match="File end magic is invalid"):
        with Reader(cut) as reader:
            list(reader.messages())
    # The old bagfile.py itself, from git history (skipped without it).
    out = subprocess.run(["git", "-C", str(ROOT), "show", ":".join(OLD_BAGFILE)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip(f"old bagfile.py not in git history: {out.stderr.strip()}")
    source = tmp_path / "old_bagfile.py"
    source.write_text(out.stdout)
    spec = importlib.util.spec_from_file_location("old_bagfile", source)
    old = importlib.util.module_from_spec(spec)
    sys.modules["old_bagfile"] = old                      # its dataclasses look it up
    try:
        spec.loader.exec_module(old)
    finally:
        del sys.modules["old_bagfile"]
    for reader in (old.read_bag, old.read_raw, old.bag_info):
        with pytest.raises(old.BagError, match="File end magic is invalid"):
            reader(cut)
    # ... and the new one reads it.
    n, _ = check_prefix(cut, rows)
    assert n > 0


# ----------------------------------------------------------- 2. an uncut bag
def test_an_uncut_bag_reads_exactly_as_before(merged, big, capfd):
    from rosbags.rosbag2 import Reader
    for bag, rows, _ in (merged, big):
        raw, types = read_raw(bag)
        assert raw == [(topic, TOPICS[topic], ns, data) for topic, ns, data in rows]
        with Reader(bag) as reader:                       # the old path, by hand
            assert raw == [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]
        contents = read_bag(bag)
        assert contents.truncated == [] and contents.warnings == []
        assert contents.counts == {JS: len(rows) // 2, CMD: len(rows) // 2}
        info = bag_info(bag)
        assert info["message_count"] == len(rows) and info["truncated"] == []
        assert info["warnings"] == []
        assert {t: v["count"] for t, v in info["topics"].items()} == contents.counts
        # The stream reading of a whole file gives what rosbags gives (so the
        # whole segments of a partly cut bag come out the same).
        found, cut = bagfile._scan_mcap(only_mcap(bag), TOPICS, None)
        assert cut is None
        assert sorted(found, key=lambda m: m[0]) == [(t, topic, d) for topic, t, d in rows]
    assert capfd.readouterr().err == ""                   # no warning for a whole bag


# ---------------------------------------------------------- 3. cut at a fraction
@pytest.mark.parametrize("fraction", [0.5, 0.1, 0.37, 0.75, 0.99])
def test_a_bag_cut_at_a_fraction_gives_every_message_before_the_cut(big, tmp_path, fraction):
    bag, rows, layout = big
    at = int(layout["size"] * fraction)
    cut = cut_copy(bag, tmp_path / "cut", at)
    lower, upper, exact = bounds(layout, data_end(only_mcap(bag), at))
    n, warnings = check_prefix(cut, rows)
    print(f"cut at {fraction:.0%} (byte {at} of {layout['size']}): {n} of {len(rows)} "
          f"messages read (bounds {lower}..{upper}); {warnings[0]}")
    assert lower <= n <= upper
    assert n == exact                      # uncompressed chunks: nothing whole is lost
    line = warnings[0]
    assert str(cut) in line and only_mcap(cut).name in line and f"byte {at}" in line
    assert f"{n} messages read" in line
    # metadata.yaml still claims every message; it is reported, not trusted.
    listed = yaml.safe_load((cut / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["message_count"]
    assert listed == len(rows)
    (t,) = read_bag(cut, warn=None).truncated
    assert (t.messages, t.listed, t.size) == (n, len(rows), at)
    assert t.lost == len(rows) - n
    assert (f"lists {len(rows)}, {len(rows) - n} lost" in line) if n < len(rows) else \
        ("none lost" in line)


def test_the_figure_a_recorder_bag_cut_at_half(merged, tmp_path):
    """The 2400-sample (12 s, 4800-message) merged recorder bag cut at 50 %."""
    bag, rows, layout = merged
    at = layout["size"] // 2
    cut = cut_copy(bag, tmp_path / "cut", at)
    lower, upper, exact = bounds(layout, data_end(only_mcap(bag), at))
    n, warnings = check_prefix(cut, rows)
    print(f"50 % cut of the {len(rows)}-message recorder bag ({layout['size']} bytes, "
          f"{len(layout['chunks'])} chunk(s)): {n} messages read (the whole chunks before "
          f"the cut hold {lower}); {warnings[0]}")
    assert len(layout["chunks"]) == 1 and lower == 0   # a lost chunk would be everything
    assert n == exact and n > len(rows) // 2          # the chunk is 85 % of the file
    assert "inside the chunk at byte" in warnings[0]


# ------------------------------------------------------ 4. at a chunk boundary
def test_a_cut_at_a_chunk_boundary_keeps_the_whole_chunks(big, tmp_path):
    bag, rows, layout = big
    (s0, e0, *_, n0), (s1, e1, *_, n1) = layout["chunks"][:2]
    # After chunk 0's record, in the message index after it, inside chunk 1's
    # record header, right after chunk 1.
    for k, (at, expected) in enumerate([(e0, n0), (e0 + 1, n0), (s1 + 20, n0),
                                        (e1, n0 + n1)]):
        cut = cut_copy(bag, tmp_path / f"cut{k}", at)
        assert data_end(only_mcap(bag), at) == at         # no zeros taken for a lost block
        lower, upper, exact = bounds(layout, at)
        n, warnings = check_prefix(cut, rows)
        assert n == lower == exact == expected, (at, n, lower)
        print(f"cut at byte {at}: {warnings[0]}")


def test_a_cut_in_the_summary_loses_nothing(big, tmp_path):
    bag, rows, layout = big
    at = layout["data_end"] + 30                           # past the data, in the summary
    n, warnings = check_prefix(cut_copy(bag, tmp_path / "cut", at), rows)
    assert n == len(rows)
    assert "summary" in warnings[0] and "none lost" in warnings[0]


def test_zeros_where_the_data_never_reached_the_disk_count_as_the_cut(big, tmp_path):
    """A power cut can leave the file's length but zeros for its last blocks."""
    bag, rows, layout = big
    at = int(layout["size"] * 0.6)
    n, warnings = check_prefix(cut_copy(bag, tmp_path / "cut", at, zeros=True), rows)
    # Read as cut where the zeros start: zero bytes just before ``at`` are
    # taken for missing too (at most the record they end is lost with them).
    z = len(only_mcap(bag).read_bytes()[:at].rstrip(b"\0"))
    assert n == bounds(layout, z)[2] >= bounds(layout, at)[2] - 1
    assert f"zeros from byte {z}" in warnings[0]
    # A file that is zeros throughout (its blocks never written): nothing to read.
    empty = cut_copy(bag, tmp_path / "zeros", 0, zeros=True)
    with pytest.raises(BagError, match="inside its MCAP header; zeros from byte 0"):
        read_bag(empty)


def test_a_topic_filter_reads_the_same_prefix(big, tmp_path):
    bag, rows, layout = big
    cut = cut_copy(bag, tmp_path / "cut", layout["size"] // 2)
    everything, _ = read_raw(cut, warn=None)
    states, types = read_raw(cut, [JS], warn=None)
    assert types == {JS: TOPICS[JS]}
    assert states == [r for r in everything if r[0] == JS]
    contents = read_bag(cut, [CMD], warn=None)
    assert set(contents.messages) == {CMD}
    assert contents.counts[CMD] == sum(1 for r in everything if r[0] == CMD)


# ----------------------------------------------------------- 5. in the header
@pytest.mark.parametrize("at", [0, 3, 8, 20, 42, 43])
def test_a_file_cut_inside_its_header_is_one_line_bag_error(big, tmp_path, at):
    bag, rows, layout = big
    assert layout["chunks"][0][0] == 43                   # magic and header record
    cut = cut_copy(bag, tmp_path / "cut", at)
    with pytest.raises(BagError) as err:
        read_bag(cut)
    line = str(err.value)
    assert "\n" not in line and str(cut) in line and only_mcap(cut).name in line
    assert "unreadable bag" in line and "no message is readable" in line
    if at < 43:
        assert "inside its MCAP header" in line
    for reader in (read_raw, bag_info):
        with pytest.raises(BagError):
            reader(cut)


def test_a_file_that_is_not_mcap_at_all_is_still_an_error(big, tmp_path):
    bag, *_ = big
    cut = cut_copy(bag, tmp_path / "cut", 1000)
    only_mcap(cut).write_bytes(os.urandom(1000))
    with pytest.raises(BagError, match="not an MCAP file"):
        read_bag(cut)


# ------------------------------------------------------ 6. compressed chunks
def test_a_cut_inside_a_compressed_chunk(tmp_path):
    rows = written_rows(12000)
    bag = write_zstd_bag(tmp_path / "zstd", rows)
    layout = walk(only_mcap(bag))
    assert len(layout["chunks"]) >= 3 and {c[2] for c in layout["chunks"]} == {"zstd"}
    assert read_raw(bag)[0] == [(t, TOPICS[t], ns, d) for t, ns, d in rows]
    s1, e1 = layout["chunks"][1][:2]
    for k, at in enumerate([layout["size"] // 2, (s1 + e1) // 2, s1 + 100, e1,
                            int(layout["size"] * 0.99)]):
        cut = cut_copy(bag, tmp_path / f"cut{k}", at)
        lower, upper, _ = bounds(layout, data_end(only_mcap(bag), at))
        n, warnings = check_prefix(cut, rows)
        print(f"zstd bag cut at byte {at} of {layout['size']}: {n} messages "
              f"(bounds {lower}..{upper}); {warnings[0]}")
        assert lower <= n <= upper


def test_a_cut_bag_of_zstd_compressed_messages(tmp_path):
    """compression_mode "message": each message's bytes are zstd; read back decompressed."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    rows = written_rows(2000)
    bag = tmp_path / "per_message"
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    writer.open()
    conns = {t: writer.add_connection(t, m, typestore=TYPESTORE) for t, m in TOPICS.items()}
    for topic, ns, data in rows:
        writer.write(conns[topic], ns, data)
    writer.close()
    assert read_raw(bag)[0] == [(t, TOPICS[t], ns, d) for t, ns, d in rows]
    n, _ = check_prefix(cut_copy(bag, tmp_path / "cut", only_mcap(bag).stat().st_size // 2),
                        rows)
    assert 0 < n < len(rows)


# ---------------------------------------------------- 7. a segmented bag
def test_a_segmented_bag_with_only_its_last_segment_cut(tmp_path):
    rows = written_rows(2400)                              # 12 s in 1 s segments
    bag = write_project_bag(tmp_path / "seg", rows, segment_s=1.0, merge=False)
    files = yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["relative_file_paths"]
    assert len(files) >= 10
    last = bag / files[-1]
    before = sum(walk(bag / f)["messages"] for f in files[:-1])
    layout = walk(last)
    for k, at in enumerate([layout["size"] // 2, 0]):     # half, and nothing at all
        cut = cut_copy(bag, tmp_path / f"cut{k}", at, file=files[-1])
        n, warnings = check_prefix(cut, rows)
        assert n == before + bounds(layout, data_end(last, at))[2]
        assert files[-1] in warnings[0]
        if at == 0:
            assert "no message of it is readable" in warnings[0]
        print(f"{len(files)} segments, the last cut at byte {at}: {n} of {len(rows)} "
              f"messages; {warnings[0]}")
        info = bag_info(cut, warn=None)
        assert info["message_count"] == n
        assert [c["file"] for c in info["truncated"]] == [files[-1]]


# ------------------------------------------------------- 8. never a crash
def test_random_cuts_give_a_prefix_or_one_line_error(tmp_path):
    """80 cuts at random bytes (seeded) of an uncompressed and a zstd bag, some with
    zeros after the cut: each gives a prefix of what was written, or a BagError."""
    import random
    rng = random.Random(20240611)
    rows = written_rows(3000)
    want = [(t, TOPICS[t], ns, d) for t, ns, d in rows]
    bags = [write_project_bag(tmp_path / "plain", rows), write_zstd_bag(tmp_path / "zstd", rows)]
    layouts = [walk(only_mcap(bag)) for bag in bags]
    read, errors = 0, 0
    for k in range(80):
        bag = bags[k % 2]
        at = rng.randrange(only_mcap(bag).stat().st_size)
        cut = cut_copy(bag, tmp_path / f"cut{k}", at, zeros=rng.random() < 0.3)
        try:
            got, _ = read_raw(cut, warn=None)
        except BagError as exc:
            # only when no chunk is whole before the cut (nothing may be readable)
            assert "\n" not in str(exc) and bounds(layouts[k % 2], at)[0] == 0, (at, str(exc))
            errors += 1
        else:
            assert got == want[:len(got)], at
            read += 1
        shutil.rmtree(cut)
    print(f"random cuts: {read} read, {errors} errors (cut before any whole message)")
    assert read >= 60


# ------------------------------------------------------------------ 9. CLI
def test_furuta_bag_info_and_analyze_on_a_cut_bag(merged, tmp_path):
    bag, rows, layout = merged
    cut = cut_copy(bag, tmp_path / "cut", layout["size"] // 2)
    n, _ = check_prefix(cut, rows)
    info, analyze = furuta("bag", "info", cut, "--json"), furuta("analyze", cut, "--json")
    for out in (info, analyze):
        assert out.returncode == 0, out.stderr[-2000:]
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("furuta: warning: ") and \
            str(cut) in lines[0], out.stderr
    facts = json.loads(info.stdout)
    assert facts["message_count"] == n
    assert facts["topics"][JS]["count"] + facts["topics"][CMD]["count"] == n
    (t,) = facts["truncated"]
    assert t["messages"] == n and t["listed"] == len(rows) and t["lost"] == len(rows) - n
    assert facts["warnings"] and facts["warnings"][0] in info.stderr
    assert json.loads(analyze.stdout)["samples"] == facts["topics"][JS]["count"]
    human = furuta("bag", "info", cut)                  # the text says it too
    assert human.returncode == 0 and f"  warning: {facts['warnings'][0]}" in human.stdout


# --------------------------------------------------------------- 10. sqlite3
def test_an_sqlite3_bag_is_read_as_before(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    rows = written_rows(200)
    bag = tmp_path / "sqlite"
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    conns = {t: writer.add_connection(t, m, typestore=TYPESTORE) for t, m in TOPICS.items()}
    for topic, ns, data in rows:
        writer.write(conns[topic], ns, data)
    writer.close()
    raw, _ = read_raw(bag, warn=None)
    assert raw == [(t, TOPICS[t], ns, d) for t, ns, d in rows]
    assert read_bag(bag).truncated == []
