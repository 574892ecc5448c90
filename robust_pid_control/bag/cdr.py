"""Little-endian CDR (XCDR1), the serialization of ROS 2 messages: ``CdrWriter`` encodes
(messages.py), ``CdrReader`` decodes (reader.py, messages.py).

Layout: a 4-byte encapsulation header ``00 01 00 00``, then the fields in order, each primitive
aligned to its own size relative to the end of the encapsulation header; a string is a uint32
length that counts its terminating NUL, then its UTF-8 bytes and the NUL; a sequence is a uint32
count followed by its elements (the elements' alignment is applied only when there is at least
one, as Fast CDR does). Only little-endian CDR is read (what every ROS 2 RMW writes).
"""

import struct

import numpy as np

ENCAPSULATION_HEADER = b"\x00\x01\x00\x00"  # CDR_LE, options 0
NS_PER_S = 1_000_000_000
TIME = struct.Struct("<iI")  # builtin_interfaces/Time or Duration: int32 sec, uint32 nanosec
U32 = struct.Struct("<I")


def aligned(pos, size):
    """Byte index ``pos`` of a message (its header included) moved up to the next multiple of
    ``size`` counted from the end of the encapsulation header."""
    return pos + -(pos - len(ENCAPSULATION_HEADER)) % size


def split_stamp(stamp_ns):
    """Nanoseconds -> (sec, nanosec) with 0 <= nanosec < 1e9, as rclpy's Time.to_msg does."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return sec, nanosec


class CdrWriter:
    """Append-only CDR buffer; offsets are relative to the end of the encapsulation header."""

    __slots__ = ("buffer",)

    def __init__(self, prefix=ENCAPSULATION_HEADER):
        self.buffer = bytearray(prefix)

    def align(self, size):
        padding = aligned(len(self.buffer), size) - len(self.buffer)
        if padding:
            self.buffer += b"\x00" * padding

    def uint32(self, value):
        self.align(4)
        self.buffer += U32.pack(value)

    def time(self, stamp_ns):
        """builtin_interfaces/Time or Duration (int32 sec, uint32 nanosec)."""
        self.align(4)
        self.buffer += TIME.pack(*split_stamp(stamp_ns))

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


class CdrReader:
    """Sequential little-endian CDR reader over one payload (offsets relative to its start)."""

    __slots__ = ("data", "pos")

    def __init__(self, data):
        data = bytes(data)
        if len(data) < 4 or data[1] != 1:
            raise ValueError("not little-endian CDR (encapsulation header "
                             f"{data[:4].hex() or 'missing'})")
        self.data, self.pos = data, len(ENCAPSULATION_HEADER)

    def align(self, size):
        self.pos = aligned(self.pos, size)

    def u32(self):
        self.align(4)
        (value,) = U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def time_ns(self):
        self.align(4)
        sec, nanosec = TIME.unpack_from(self.data, self.pos)
        self.pos += 8
        return sec * NS_PER_S + nanosec

    def string(self):
        length = self.u32()
        end = self.pos + length
        if length == 0 or end > len(self.data):
            raise ValueError("string runs past the end of the message")
        text = self.data[self.pos:end - 1].decode("utf-8")
        self.pos = end
        return text

    def strings(self):
        return [self.string() for _ in range(self.u32())]

    def float64s(self):
        """(offset of the first value, count) of a float64 sequence; the cursor moves past it."""
        count = self.u32()
        if count:
            self.align(8)
        offset = self.pos
        self.pos += 8 * count
        if self.pos > len(self.data):
            raise ValueError("float64 sequence runs past the end of the message")
        return offset, count

    def float64_array(self):
        offset, count = self.float64s()
        return np.frombuffer(self.data, "<f8", count, offset).copy()
