"""Fast bulk reading of rosbag2 MCAP bags (ours, ``simulate --output``'s, ``ros2 bag record -s mcap``'s).

The MCAP records are parsed here with numpy, never one Python object per message:

* the top-level records are walked (one step per chunk); each chunk is decompressed (none, zstd,
  lz4) and its Message Index records give every message's offset, so the message records of a
  channel are located with a few vectorized gathers (a chunk without indexes — e.g. the torn end
  of an unclosed file — is walked record by record instead);
* a topic's messages are kept as ``Segment``s (a byte buffer and the payload start/length per
  message) and decoded on request: ``sensor_msgs/JointState`` messages of one byte length whose
  non-numeric bytes (names, counts, frame_id) equal the first one's are decoded as a whole block
  (``np.lib.stride_tricks`` view or one gather, float64 columns at offsets found from the CDR
  layout); any other message goes through the per-message CDR parser.

The CDR payloads (little-endian XCDR1) are read with cdr.py's ``CdrReader``.

A file that was not closed (no footer) is read up to its last complete record; ``BagContents``
says so in ``warnings``. Problems that leave nothing to read raise ``BagReadError`` (one line).
"""

import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from robust_pid_control.bag.cdr import NS_PER_S, CdrReader, aligned
from robust_pid_control.bag.messages import string_from_cdr

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
_RECORD_HEAD = 9  # opcode u8 + length u64
_MESSAGE_HEAD = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")
JOINT_STATE = "sensor_msgs/msg/JointState"


class BagReadError(ValueError):
    """The path cannot be read as a bag; the message names the path and the problem."""


# -- raw messages ----------------------------------------------------------------------------

@dataclass
class Segment:
    """Messages of one topic in one buffer: payload k is ``buffer[starts[k]:starts[k] + lengths[k]]``."""

    buffer: np.ndarray  # uint8
    starts: np.ndarray  # int64
    lengths: np.ndarray  # int64
    log_time_ns: np.ndarray  # int64


@dataclass
class MessageSet:
    """All messages of one topic, in file order."""

    topic: str
    type_name: str
    segments: list = field(default_factory=list)

    @property
    def count(self):
        return sum(s.starts.size for s in self.segments)

    def log_time_ns(self):
        return _concat([s.log_time_ns for s in self.segments], np.int64)

    def payloads(self):
        """Each message's CDR bytes (a Python object per message: for small topics)."""
        for segment in self.segments:
            buffer = segment.buffer
            for start, length in zip(segment.starts.tolist(), segment.lengths.tolist(), strict=True):
                yield bytes(buffer[start:start + length])


@dataclass
class BagContents:
    """What was read from a bag: topics and types, raw messages, metadata records, warnings."""

    path: Path
    files: list
    closed: bool
    topics: dict  # topic -> type name
    messages: dict  # topic -> MessageSet
    metadata: dict  # MCAP metadata record name -> {key: value} (last record wins)
    warnings: list = field(default_factory=list)

    @property
    def message_count(self):
        return sum(m.count for m in self.messages.values())

    def count(self, topic):
        return self.messages[topic].count if topic in self.messages else 0

    def strings(self, topic):
        """[(log_time_ns, text)] of a std_msgs/String topic."""
        messages = self.messages.get(topic)
        if messages is None:
            return []
        return [(t, string_from_cdr(p)) for t, p in zip(messages.log_time_ns().tolist(), messages.payloads(),
                                                       strict=True)]

    def joint_states(self, topic):
        """The ``JointStateSeries`` of a sensor_msgs/JointState topic (None when absent)."""
        messages = self.messages.get(topic)
        return None if messages is None else decode_joint_states(messages)


def _concat(arrays, dtype):
    return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.empty(0, dtype)


# -- CDR payloads ------------------------------------------------------------------------------

@dataclass(frozen=True)
class JointStateLayout:
    """Where a JointState's fields sit in its CDR bytes (for messages with these names)."""

    length: int
    frame_id: str
    names: tuple
    arrays: tuple  # ((offset, count) of position, velocity, effort)

    def constant_spans(self):
        """[(start, end)] byte spans equal in every message of this layout (all but stamp and values)."""
        varying = [(4, 12), *((o, o + 8 * c) for o, c in self.arrays if c)]
        spans, cursor = [], 0
        for start, end in sorted(varying):
            if start > cursor:
                spans.append((cursor, start))
            cursor = max(cursor, end)
        if cursor < self.length:
            spans.append((cursor, self.length))
        return spans


def joint_state_layout(payload):
    """(layout, stamp_ns) of one JointState CDR payload; ValueError if it is not one."""
    reader = CdrReader(payload)
    stamp = reader.time_ns()
    frame_id = reader.string()
    names = tuple(reader.strings())
    arrays = tuple(reader.float64s() for _ in range(3))
    if reader.pos != len(reader.data):
        raise ValueError(f"{len(reader.data) - reader.pos} unexpected bytes after the effort array")
    return JointStateLayout(len(reader.data), frame_id, names, arrays), stamp


@dataclass
class JointStateGroup:
    """Messages of one layout: ``rows`` index the topic's messages; values (k, count) per field."""

    frame_id: str
    names: tuple
    rows: list = field(default_factory=list)
    position: list = field(default_factory=list)
    velocity: list = field(default_factory=list)
    effort: list = field(default_factory=list)

    def finish(self):
        self.rows = _concat(self.rows, np.int64)
        for name in ("position", "velocity", "effort"):
            parts = getattr(self, name)
            width = parts[0].shape[1] if parts else 0
            setattr(self, name, np.concatenate(parts) if parts else np.empty((0, width)))


@dataclass
class JointStateSeries:
    """A JointState topic decoded: header stamps (N,), log times (N,) and groups of one layout each."""

    topic: str
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    groups: list

    @property
    def count(self):
        return self.stamp_ns.size

    def frame_ids(self):
        """The frame_id of every message (N,) (object array)."""
        result = np.empty(self.count, dtype=object)
        for group in self.groups:
            result[group.rows] = group.frame_id
        return result

    def _single_group(self):
        """The only group when it holds every message in order (then values need no scatter)."""
        if len(self.groups) == 1 and self.groups[0].rows.size == self.count:
            rows = self.groups[0].rows
            if rows.size == 0 or (rows[0] == 0 and rows[-1] == rows.size - 1 and np.all(np.diff(rows) == 1)):
                return self.groups[0]
        return None

    def columns(self, field_name="position"):
        """{name: (N,) values of ``field_name``}, NaN where a message lacks the name (internals)."""
        single = self._single_group()
        if single is not None:
            values = getattr(single, field_name)
            if values.shape[1] == len(single.names):
                return {name: values[:, i] for i, name in enumerate(single.names)}
            return {}
        columns = {}
        for group in self.groups:
            values = getattr(group, field_name)
            if values.shape[1] != len(group.names):
                continue
            for i, name in enumerate(group.names):
                column = columns.get(name)
                if column is None:
                    column = columns[name] = np.full(self.count, np.nan)
                column[group.rows] = values[:, i]
        return columns

    def field(self, field_name, names):
        """(N, len(names)) values of ``field_name`` in ``names`` order (NaN where missing).

        A message with an empty ``name`` list and exactly len(names) values is taken in order."""
        names = list(names)
        single = self._single_group()
        if single is not None and list(single.names) == names:
            values = getattr(single, field_name)
            if values.shape[1] == len(names):
                return values
        result = np.full((self.count, len(names)), np.nan)
        for group in self.groups:
            values = getattr(group, field_name)
            if not group.names and values.shape[1] == len(names):
                result[group.rows] = values
                continue
            if values.shape[1] != len(group.names):
                continue
            index = {name: i for i, name in enumerate(group.names)}
            for j, name in enumerate(names):
                if name in index:
                    result[group.rows, j] = values[:, index[name]]
        return result


def _gather_block(segment, rows, length):
    """(k, length) uint8 payload bytes of ``rows`` of ``segment`` (a view when evenly spaced)."""
    starts = segment.starts[rows]
    if starts.size > 1:
        steps = np.diff(starts)
        if steps[0] >= length and np.all(steps == steps[0]):
            base = segment.buffer[starts[0]:]
            return np.lib.stride_tricks.as_strided(base, shape=(starts.size, length), strides=(int(steps[0]), 1),
                                                   writeable=False)
    return segment.buffer[starts[:, None] + np.arange(length)]


def _columns(block, offset, count):
    return block[:, offset:offset + 8 * count].copy().view("<f8") if count else np.empty((block.shape[0], 0))


def decode_joint_states(messages):
    """Decode a MessageSet of sensor_msgs/JointState into a ``JointStateSeries`` (vectorized).

    Per segment and payload length: the first remaining message fixes a layout, every message
    whose constant bytes match it is decoded in one block, the rest go round again."""
    if messages.type_name != JOINT_STATE:
        raise BagReadError(f"topic {messages.topic} has type {messages.type_name}; expected {JOINT_STATE}")
    stamps = np.empty(messages.count, dtype=np.int64)
    groups = {}
    row0 = 0
    for segment in messages.segments:
        lengths = segment.lengths
        uniform = lengths.size == 0 or lengths.min() == lengths.max()
        for length in (lengths[:1] if uniform else np.unique(lengths)).tolist():
            rows = np.arange(lengths.size) if uniform else np.flatnonzero(lengths == length)
            while rows.size:
                first = segment.starts[rows[0]]
                payload = bytes(segment.buffer[first:first + length])
                layout = _checked_layout(messages.topic, payload)[0]
                block = _gather_block(segment, rows, length)
                template = np.frombuffer(payload, np.uint8)
                same = np.ones(rows.size, dtype=bool)
                for start, end in layout.constant_spans():
                    same &= (block[:, start:end] == template[start:end]).all(axis=1)
                if same.all():
                    _add_block(groups, layout, block, row0 + rows, stamps)
                    break
                _add_block(groups, layout, block[same], row0 + rows[same], stamps)
                rows = rows[~same]
        row0 += lengths.size
    for group in groups.values():
        group.finish()
    return JointStateSeries(messages.topic, stamps, messages.log_time_ns(), list(groups.values()))


def _checked_layout(topic, payload):
    try:
        return joint_state_layout(payload)
    except (ValueError, struct.error, UnicodeDecodeError) as error:
        raise BagReadError(f"a message on {topic} is not a valid {JOINT_STATE}: {error}") from None


def _add_block(groups, layout, block, rows, stamps):
    key = (layout.frame_id, layout.names, tuple(c for _, c in layout.arrays))
    group = groups.get(key)
    if group is None:
        group = groups[key] = JointStateGroup(layout.frame_id, layout.names)
    time = block[:, 4:12].copy().view("<u4")
    stamps[rows] = time[:, 0].view("<i4").astype(np.int64) * NS_PER_S + time[:, 1]
    group.rows.append(rows)
    for name, (offset, count) in zip(("position", "velocity", "effort"), layout.arrays, strict=True):
        getattr(group, name).append(_columns(block, offset, count))


def decode_joint_trajectory(payload):
    """(header stamp ns, joint names, times_ns (K,), positions, velocities, accelerations (K, n)).

    Points with n positions, velocities and accelerations and no effort repeat one byte layout
    every one or two points (CDR alignment), so after the first point they are decoded as a
    strided block; anything else point by point."""
    reader = CdrReader(payload)
    stamp = reader.time_ns()
    reader.string()
    names = reader.strings()
    n, count = len(names), reader.u32()
    parts = [[], [], [], []]  # times, positions, velocities, accelerations: lists of (k, ·) arrays

    def slow(points):
        for _ in range(points):
            for values in parts[1:]:
                array = reader.float64_array()
                if array.size != n:
                    raise ValueError(f"every point needs {n} positions, velocities and accelerations")
                values.append(array[None, :])
            reader.float64s()  # effort
            parts[0].append(np.array([reader.time_ns()], dtype=np.int64))

    slow(min(count, 1))
    fast = _trajectory_points_fast(reader, count - 1, n) if count > 9 else None
    if fast is not None:
        for values, array in zip(parts, fast[:4], strict=True):
            values.append(array)
        slow(fast[4])
    else:
        slow(count - 1 if count else 0)
    times = np.concatenate(parts[0]) if parts[0] else np.empty(0, dtype=np.int64)
    arrays = [np.concatenate(values) if values else np.empty((0, n)) for values in parts[1:]]
    return stamp, names, times, *arrays


def _trajectory_points_fast(reader, count, n):
    """(times, positions, velocities, accelerations, points left) decoding ``count`` points with one
    repeating layout in a strided block (the reader moves past them), or None."""
    start = reader.pos
    probe = CdrReader.__new__(CdrReader)
    probe.data, probe.pos = reader.data, start
    layouts = []  # per point: (start, [count offsets], [value offsets], time offset), relative to start
    for _ in range(4):
        point = probe.pos
        count_offsets, value_offsets = [], []
        for expected in (n, n, n, 0):
            count_offsets.append(aligned(probe.pos, 4) - point)
            offset, found = probe.float64s()
            if found != expected:
                return None
            value_offsets.append(offset - point)
        time_offset = aligned(probe.pos, 4) - point
        probe.time_ns()
        layouts.append((point - start, tuple(count_offsets), tuple(value_offsets[:3]), time_offset))
    period = None
    for p in (1, 2):
        shifts = {layouts[i + p][0] - layouts[i][0] for i in range(4 - p)}
        if len(shifts) == 1 and next(iter(shifts)) % 8 == 0 and all(
                layouts[i + p][1:] == layouts[i][1:] for i in range(4 - p)):
            period, stride = p, shifts.pop()
            break
    if period is None:
        return None
    groups = count // period
    data = np.frombuffer(reader.data, np.uint8)
    if start + groups * stride > len(data):
        return None
    block = np.lib.stride_tricks.as_strided(data[start:], shape=(groups, stride), strides=(stride, 1))
    total = groups * period
    times = np.empty(total, dtype=np.int64)
    values = [np.empty((total, n)) for _ in range(3)]
    for i, (point, count_offsets, value_offsets, time_offset) in enumerate(layouts[:period]):
        for offset, expected in zip(count_offsets, (n, n, n, 0), strict=True):
            at = point + offset
            if not np.all(block[:, at:at + 4].copy().view("<u4")[:, 0] == expected):
                return None
        for array, offset in zip(values, value_offsets, strict=True):
            at = point + offset
            array[i::period] = block[:, at:at + 8 * n].copy().view("<f8")
        at = point + time_offset
        pair = block[:, at:at + 8].copy().view("<u4")
        times[i::period] = pair[:, 0].view("<i4").astype(np.int64) * NS_PER_S + pair[:, 1]
    reader.pos = start + groups * stride
    return times, *values, count - total


# -- MCAP files ------------------------------------------------------------------------------

def _string(data, pos):
    (length,) = _U32.unpack_from(data, pos)
    end = pos + 4 + length
    if end > len(data):
        raise ValueError("string runs past the end of its record")
    return bytes(data[pos + 4:end]).decode("utf-8"), end


def _string_map(data, pos):
    (size,) = _U32.unpack_from(data, pos)
    pos, end, result = pos + 4, pos + 4 + size, {}
    while pos < end:
        key, pos = _string(data, pos)
        result[key], pos = _string(data, pos)
    return result, end


class _FileScan:
    """State of reading one MCAP file: schemas, channels, per-channel segments, metadata."""

    def __init__(self, path, wanted):
        self.path, self.wanted = path, wanted
        self.schemas, self.channels, self.metadata = {}, {}, {}
        self.segments = {}  # channel id -> [Segment]
        self.loose = {}  # channel id -> ([starts], [lengths], [times]) for un-chunked messages
        self.closed = False
        self.error = ""

    # Records other than messages (schemas, channels, metadata) -------------------------------
    def other_record(self, op, data, pos, end):
        if op == OP_SCHEMA:
            (schema_id,) = _U16.unpack_from(data, pos)
            name, _ = _string(data, pos + 2)
            self.schemas[schema_id] = name
        elif op == OP_CHANNEL:
            channel_id, schema_id = struct.unpack_from("<HH", data, pos)
            topic, p = _string(data, pos + 4)
            encoding, _ = _string(data, p)
            self.channels[channel_id] = (topic, schema_id, encoding)
        elif op == OP_METADATA:
            name, p = _string(data, pos)
            self.metadata[name] = _string_map(data, p)[0]

    def wants(self, channel_id):
        channel = self.channels.get(channel_id)
        return channel is not None and (self.wanted is None or self.wanted(channel[0]))

    # Chunks ------------------------------------------------------------------------------------
    def chunk(self, data, pos, end, indexes):
        _, _, size, _ = _CHUNK_HEAD.unpack_from(data, pos)
        compression, p = _string(data, pos + _CHUNK_HEAD.size)
        (records_length,) = _U64.unpack_from(data, p)
        p += 8
        if p + records_length > end:
            raise ValueError("chunk records run past the end of the chunk")
        if compression == "":
            buffer, base = self.array, p
        else:
            raw = bytes(data[p:p + records_length])
            try:
                if compression == "zstd":
                    import zstandard

                    records = zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
                elif compression == "lz4":
                    import lz4.frame

                    records = lz4.frame.decompress(raw)
                else:
                    raise ValueError(f"unsupported chunk compression {compression!r}")
            except ImportError as error:   # the bag is fine: say what to install
                package = "zstandard" if compression == "zstd" else "lz4"
                raise BagReadError(f"{self.path} has {compression} chunks, which need the Python package "
                                   f"{package} ({error}): pip install {package}, or apt install "
                                   f"python3-{package}") from None
            if len(records) != size:
                raise ValueError("chunk decompressed to the wrong size")
            buffer, base, records_length = np.frombuffer(records, np.uint8), 0, size
        if not (indexes and self._indexed_chunk(buffer, base, records_length, indexes)):
            self._walk_chunk(buffer, base, records_length)

    def _indexed_chunk(self, buffer, base, length, indexes):
        """Locate messages from the chunk's Message Index records; False if they miss any."""
        offsets = np.concatenate([entries[:, 1] for entries in indexes.values()]).astype(np.int64)
        channels = np.concatenate([np.full(len(e), c, dtype=np.int64) for c, e in indexes.items()])
        times = np.concatenate([entries[:, 0] for entries in indexes.values()]).astype(np.int64)
        order = np.argsort(offsets, kind="stable")
        offsets, channels, times = offsets[order], channels[order], times[order]
        if offsets.size and (offsets[0] < 0 or offsets[-1] + _RECORD_HEAD + _MESSAGE_HEAD > length):
            return False
        absolute = base + offsets
        if not np.all(buffer[absolute] == OP_MESSAGE):
            return False
        record_lengths = buffer[absolute[:, None] + np.arange(1, 9)].copy().view("<u8")[:, 0].astype(np.int64)
        ends = offsets + _RECORD_HEAD + record_lengths
        if np.any(record_lengths < _MESSAGE_HEAD) or (ends.size and ends[-1] > length):
            return False
        record_channels = buffer[absolute[:, None] + np.arange(9, 11)].copy().view("<u2")[:, 0]
        if np.any(record_channels != channels):
            return False
        # The gaps between messages hold schemas and channels; a message there = incomplete index.
        gap_starts = np.concatenate([[0], ends])
        gap_ends = np.concatenate([offsets, [length]])
        if np.any(gap_ends < gap_starts):
            return False
        for start, end in zip(gap_starts[gap_ends > gap_starts].tolist(), gap_ends[gap_ends > gap_starts].tolist(),
                              strict=True):
            if self._walk_chunk(buffer, base + start, end - start, messages=False):
                return False
        for channel_id in np.unique(channels).tolist():
            if self.wants(channel_id):
                mask = channels == channel_id
                self.segments.setdefault(channel_id, []).append(Segment(
                    buffer, absolute[mask] + _RECORD_HEAD + _MESSAGE_HEAD, record_lengths[mask] - _MESSAGE_HEAD,
                    times[mask]))
        return True

    def _walk_chunk(self, buffer, base, length, messages=True):
        """Walk records one by one; returns True if a message was seen with ``messages=False``."""
        data = memoryview(buffer)[base:base + length] if isinstance(buffer, np.ndarray) else buffer
        pos, found, wanted = 0, {}, {}
        unpack_head, unpack_message = _U64.unpack_from, struct.Struct("<HIQ").unpack_from
        while pos < length:
            if pos + _RECORD_HEAD > length:
                raise ValueError("truncated record inside a chunk")
            op = data[pos]
            (size,) = unpack_head(data, pos + 1)
            start = pos + _RECORD_HEAD
            end = start + size
            if end > length:
                raise ValueError("record runs past the end of its chunk")
            if op == OP_MESSAGE:
                if not messages:
                    return True
                channel_id, _, log_time = unpack_message(data, start)
                entry = found.get(channel_id)
                if entry is None:
                    if channel_id not in wanted:
                        wanted[channel_id] = self.wants(channel_id)
                    if wanted[channel_id]:
                        entry = found[channel_id] = ([], [], [])
                if entry is not None:
                    entry[0].append(base + start + _MESSAGE_HEAD)
                    entry[1].append(size - _MESSAGE_HEAD)
                    entry[2].append(log_time)
            else:
                self.other_record(op, data, start, end)
                wanted.clear()
            pos = end
        for channel_id, (starts, lengths, times) in found.items():
            self.segments.setdefault(channel_id, []).append(Segment(
                buffer, np.array(starts, np.int64), np.array(lengths, np.int64), np.array(times, np.int64)))
        return False

    # The file ---------------------------------------------------------------------------------
    def read(self):
        try:
            with self.path.open("rb") as stream:
                if self.path.stat().st_size == 0:
                    raise BagReadError(f"{self.path} is empty")
                data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as error:
            raise BagReadError(f"cannot read {self.path}: {error.strerror or error}") from None
        if data[:8] != MAGIC:
            raise BagReadError(f"{self.path} is not an MCAP file (bad magic bytes)")
        self.array = np.frombuffer(data, np.uint8)
        try:
            self._records(data)
        except BagReadError:
            raise
        except (ValueError, struct.error, UnicodeDecodeError, IndexError) as error:
            self.closed = False
            self.error = str(error) or type(error).__name__
        for channel_id, (starts, lengths, times) in self.loose.items():
            self.segments.setdefault(channel_id, []).append(Segment(
                self.array, np.array(starts, np.int64), np.array(lengths, np.int64), np.array(times, np.int64)))
        return self

    def _records(self, data):
        size, pos = len(data), len(MAGIC)
        pending = None  # (chunk position, end, {channel: (k, 2) index entries})
        while True:
            if pos + _RECORD_HEAD > size:
                if pending:
                    self.chunk(data, *pending)
                self.error = self.error or ("no footer" if pos >= size else "truncated record")
                return
            op = data[pos]
            (length,) = _U64.unpack_from(data, pos + 1)
            start, end = pos + _RECORD_HEAD, pos + _RECORD_HEAD + length
            if end > size:
                if pending:
                    self.chunk(data, *pending)
                self.error = f"record at byte {pos} is cut off (file truncated)"
                return
            if op == OP_MESSAGE_INDEX and pending is not None:
                (channel_id,) = _U16.unpack_from(data, start)
                (count,) = _U32.unpack_from(data, start + 2)
                entries = np.frombuffer(data, "<u8", count // 8, start + 6).reshape(-1, 2)
                pending[2][channel_id] = entries
                pos = end
                continue
            if pending is not None:
                self.chunk(data, *pending)
                pending = None
            if op == OP_CHUNK:
                pending = (start, end, {})
            elif op == OP_MESSAGE:
                channel_id, _, log_time = struct.unpack_from("<HIQ", data, start)
                if self.wants(channel_id):
                    entry = self.loose.setdefault(channel_id, ([], [], []))
                    entry[0].append(start + _MESSAGE_HEAD)
                    entry[1].append(length - _MESSAGE_HEAD)
                    entry[2].append(log_time)
            elif op == OP_FOOTER:
                self.closed = data[end:end + 8] == MAGIC
                if not self.closed:
                    self.error = "footer without the closing magic bytes"
                return
            elif op == OP_DATA_END:
                pass
            else:
                self.other_record(op, data, start, end)
            pos = end


# -- bags ------------------------------------------------------------------------------------

def bag_files(path):
    """(bag path, [.mcap files], metadata.yaml found) for a bag directory or one .mcap file."""
    path = Path(path)
    if not path.exists():
        raise BagReadError(f"{path}: no such file or directory")
    if path.is_file():
        return path, [path], False
    if not path.is_dir():
        raise BagReadError(f"{path} is neither a bag directory nor an .mcap file")
    metadata = path / "metadata.yaml"
    files = []
    if metadata.is_file():
        try:
            information = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
            storage = information.get("storage_identifier", "mcap")
            if storage != "mcap":
                raise BagReadError(f"{path} uses storage {storage!r}; only mcap bags are supported")
            files = [path / name for name in information.get("relative_file_paths", [])]
        except (yaml.YAMLError, KeyError, TypeError, AttributeError, OSError):
            raise BagReadError(f"{metadata} is not a rosbag2 metadata file") from None
    files = [f for f in files if f.is_file()] or sorted(path.glob("*.mcap"))
    if not files:
        raise BagReadError(f"{path} is not a bag: no metadata.yaml and no .mcap file in it")
    return path, files, metadata.is_file()


def read_bag(path, topics=None):
    """Read a bag (directory or .mcap file); ``topics`` limits the messages kept: None = all, a
    collection of names, or a predicate ``topics(name) -> bool``."""
    bag_path, files, has_metadata = bag_files(path)
    wanted = None if topics is None else topics if callable(topics) else set(topics).__contains__
    found_topics, message_sets, metadata, warnings = {}, {}, {}, []
    closed = True
    for file in files:
        scan = _FileScan(file, wanted).read()
        metadata.update(scan.metadata)
        for channel_id, (topic, schema_id, encoding) in scan.channels.items():
            type_name = scan.schemas.get(schema_id, "")
            found_topics.setdefault(topic, type_name)
            if encoding != "cdr" and (wanted is None or wanted(topic)):
                raise BagReadError(f"{file}: topic {topic} is encoded as {encoding!r}; only cdr is supported")
            if channel_id in scan.segments:
                message_set = message_sets.setdefault(topic, MessageSet(topic, type_name))
                message_set.segments.extend(scan.segments[channel_id])
        if not scan.closed:
            closed = False
            warnings.append(f"{file.name}: bag was not closed properly ({scan.error}); analyzing "
                            f"{sum(s.starts.size for v in scan.segments.values() for s in v)} messages "
                            "up to the last complete chunk")
    if closed and not has_metadata and bag_path.is_dir():
        warnings.append(f"{bag_path} has no metadata.yaml (recording not finalized); read the .mcap files")
    return BagContents(bag_path, files, closed, found_topics, message_sets, metadata, warnings)
