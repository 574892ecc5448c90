"""ROS-free CDR serialization of the loop's messages (byte-identical to rclpy's serialize_message).

The offline simulator writes tens of thousands of messages per run, so the packing is hand-rolled
with ``struct``/numpy instead of a dynamic serializer. Layout (XCDR1, little endian): a 4-byte
encapsulation header ``00 01 00 00``, then the fields in order, each aligned to its own size
relative to the end of the encapsulation header; a sequence is a uint32 count followed by its
elements (the elements' alignment is applied only when there is at least one, as Fast CDR does).
"""

import struct
from functools import lru_cache

import numpy as np

ENCAPSULATION_HEADER = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_NS_PER_S = 1_000_000_000
_TIME = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_HEADER_STAMP_OFFSET = len(ENCAPSULATION_HEADER)  # header.stamp is a message's first field


class _CdrWriter:
    """Append-only CDR buffer; offsets are relative to the end of the encapsulation header."""

    __slots__ = ("buffer",)

    def __init__(self, prefix=ENCAPSULATION_HEADER):
        self.buffer = bytearray(prefix)

    def align(self, size):
        padding = -(len(self.buffer) - len(ENCAPSULATION_HEADER)) % size
        if padding:
            self.buffer += b"\x00" * padding

    def uint32(self, value):
        self.align(4)
        self.buffer += _U32.pack(value)

    def time(self, stamp_ns):
        """builtin_interfaces/Time or Duration (int32 sec, uint32 nanosec)."""
        self.align(4)
        self.buffer += _TIME.pack(*split_stamp(stamp_ns))

    def string(self, text):
        data = text.encode("utf-8")
        self.uint32(len(data) + 1)  # the length counts the terminating NUL
        self.buffer += data
        self.buffer += b"\x00"

    def string_sequence(self, texts):
        self.uint32(len(texts))
        for text in texts:
            self.string(text)

    def float64_sequence(self, values):
        array = np.ascontiguousarray(values, dtype="<f8").ravel()
        self.uint32(array.size)
        if array.size:
            self.align(8)
            self.buffer += array.tobytes()


def split_stamp(stamp_ns):
    """Nanoseconds -> (sec, nanosec) with 0 <= nanosec < 1e9, as rclpy's Time.to_msg does."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return sec, nanosec


def header_stamp_ns(cdr, offset=_HEADER_STAMP_OFFSET):
    """``header.stamp`` (ns) of a CDR message whose first field is std_msgs/Header."""
    sec, nanosec = _TIME.unpack_from(cdr, offset)
    return sec * _NS_PER_S + nanosec


@lru_cache(maxsize=64)
def _joint_state_prefix(frame_id, names):
    """Bytes of a JointState up to (excluding) ``position``, with a zero stamp: names repeat."""
    writer = _CdrWriter()
    writer.time(0)
    writer.string(frame_id)
    writer.string_sequence(names)
    return bytes(writer.buffer)


def joint_state_cdr(stamp_ns, names, position, velocity=(), effort=(), frame_id=""):
    """sensor_msgs/msg/JointState as CDR bytes."""
    writer = _CdrWriter(_joint_state_prefix(frame_id, tuple(names)))
    writer.buffer[4:12] = _TIME.pack(*split_stamp(stamp_ns))
    writer.float64_sequence(position)
    writer.float64_sequence(velocity)
    writer.float64_sequence(effort)
    return bytes(writer.buffer)


class FixedJointState:
    """sensor_msgs/msg/JointState of one fixed layout — these ``names`` and ``frame_id``, and
    ``counts`` = (number of positions, velocities, efforts) — encoded and decoded with one
    ``struct`` call: the loop's hot path. The bytes are ``joint_state_cdr``'s (the bags' codec),
    so nodes and bags write the same messages.

    ``decode`` returns None for any message of another layout (other names, frame_id or
    counts, another encapsulation): the caller falls back to a general parser for those."""

    __slots__ = ("_constant", "_count_indices", "_struct", "counts", "frame_id", "names", "size")

    def __init__(self, names, counts, frame_id=""):
        self.names, self.counts, self.frame_id = tuple(names), tuple(int(c) for c in counts), frame_id
        prefix = _joint_state_prefix(frame_id, self.names)
        self._constant = prefix[12:]        # frame_id and names: everything after the stamp
        layout = [f"<iI{len(self._constant)}s"]
        offset = len(prefix) - len(ENCAPSULATION_HEADER)   # CDR offsets exclude the header
        self._count_indices = []
        index = 3
        for count in self.counts:
            layout.append(f"{-offset % 4}xI")
            offset += -offset % 4 + 4
            self._count_indices.append(index)
            index += 1 + count
            if count:
                layout.append(f"{-offset % 8}x{count}d")
                offset += -offset % 8 + 8 * count
        self._struct = struct.Struct("".join(layout))
        self.size = len(ENCAPSULATION_HEADER) + self._struct.size

    def encode(self, stamp_ns, position=(), velocity=(), effort=()):
        """The message as CDR bytes; each sequence must have its layout's count."""
        values = [*split_stamp(stamp_ns), self._constant]
        for count, field in zip(self.counts, (position, velocity, effort), strict=True):
            if len(field) != count:
                raise ValueError(f"{len(field)} values where the layout has {count}")
            values.append(count)
            values.extend(field)
        return ENCAPSULATION_HEADER + self._struct.pack(*values)

    def decode(self, cdr):
        """(stamp_ns, position, velocity, effort) as float tuples, or None if ``cdr`` is not
        a JointState of this layout."""
        if len(cdr) != self.size or cdr[:4] != ENCAPSULATION_HEADER:
            return None
        values = self._struct.unpack_from(cdr, len(ENCAPSULATION_HEADER))
        if values[2] != self._constant:
            return None
        fields = []
        for index, count in zip(self._count_indices, self.counts, strict=True):
            if values[index] != count:
                return None
            fields.append(values[index + 1:index + 1 + count])
        return values[0] * _NS_PER_S + values[1], *fields


def joint_trajectory_cdr(stamp_ns, joint_names, times_ns, positions, velocities=None,
                         accelerations=None, frame_id=""):
    """trajectory_msgs/msg/JointTrajectory as CDR bytes.

    ``times_ns[k]`` is point k's ``time_from_start``; ``positions[k]`` (and ``velocities[k]``,
    ``accelerations[k]`` when given) its per-joint values. ``effort`` is left empty.
    """
    writer = _CdrWriter()
    writer.time(stamp_ns)
    writer.string(frame_id)
    writer.string_sequence(list(joint_names))
    writer.uint32(len(times_ns))
    for index, time_ns in enumerate(times_ns):
        writer.float64_sequence(positions[index])
        writer.float64_sequence(() if velocities is None else velocities[index])
        writer.float64_sequence(() if accelerations is None else accelerations[index])
        writer.float64_sequence(())
        writer.time(time_ns)
    return bytes(writer.buffer)


def clock_cdr(stamp_ns):
    """rosgraph_msgs/msg/Clock as CDR bytes."""
    return ENCAPSULATION_HEADER + _TIME.pack(*split_stamp(stamp_ns))


def string_cdr(text):
    """std_msgs/msg/String as CDR bytes."""
    writer = _CdrWriter()
    writer.string(text)
    return bytes(writer.buffer)


def string_from_cdr(cdr):
    """The ``data`` of a std_msgs/msg/String in CDR (the inverse of ``string_cdr``)."""
    (length,) = _U32.unpack_from(cdr, len(ENCAPSULATION_HEADER))
    start = len(ENCAPSULATION_HEADER) + 4
    return bytes(cdr[start:start + max(length - 1, 0)]).decode("utf-8")
