"""ROS-free CDR serialization of the loop's messages (byte-identical to rclpy's serialize_message).

The offline simulator writes tens of thousands of messages per run, so the packing is hand-rolled
with ``struct``/numpy instead of a dynamic serializer, on the CDR codec of cdr.py.
"""

import struct
from functools import lru_cache

from robust_pid_control.bag.cdr import ENCAPSULATION_HEADER, NS_PER_S, TIME, CdrReader, split_stamp
from robust_pid_control.bag.cdr import CdrWriter as _CdrWriter  # looked up here (test_bag_writer.py sees the padding)

_HEADER_STAMP_OFFSET = len(ENCAPSULATION_HEADER)  # header.stamp is a message's first field


def header_stamp_ns(cdr, offset=_HEADER_STAMP_OFFSET):
    """``header.stamp`` (ns) of a CDR message whose first field is std_msgs/Header."""
    sec, nanosec = TIME.unpack_from(cdr, offset)
    return sec * NS_PER_S + nanosec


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
    writer.buffer[4:12] = TIME.pack(*split_stamp(stamp_ns))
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
        return values[0] * NS_PER_S + values[1], *fields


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
    return ENCAPSULATION_HEADER + TIME.pack(*split_stamp(stamp_ns))


def string_cdr(text):
    """std_msgs/msg/String as CDR bytes."""
    writer = _CdrWriter()
    writer.string(text)
    return bytes(writer.buffer)


def string_from_cdr(cdr):
    """The ``data`` of a std_msgs/msg/String in CDR (the inverse of ``string_cdr``); ValueError
    if ``cdr`` is not one."""
    return CdrReader(cdr).string()
