"""Read what is readable of an MCAP file, closed or not (e.g. the recorder was SIGKILLed).

The writer flushes every complete chunk, so an unclosed file holds its header, the complete
chunks (schemas, channels, messages) and possibly a torn last chunk; this module reads records
in file order until the first one that cannot be read and reports whether the file was closed.
"""

from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader


@dataclass(frozen=True)
class RecoveredMessage:
    """One message as stored: topic, type, times (ns) and the CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class RecoveredBag:
    """Everything readable from one MCAP file."""

    path: Path
    closed: bool
    messages: list = field(default_factory=list)
    schemas: dict = field(default_factory=dict)  # id -> mcap Schema
    channels: dict = field(default_factory=dict)  # id -> mcap Channel
    metadata: dict = field(default_factory=dict)  # record name -> {key: value} (last record wins)
    error: str = ""  # why reading stopped early ("" when the file was closed and intact)

    @property
    def problem(self):
        """One line for the user: "" for a closed bag, else what happened to it."""
        if self.closed:
            return ""
        return (f"{self.path} was not closed (recording interrupted): recovered {len(self.messages)} "
                f"messages up to the last complete chunk ({self.error})")

    def decoded_messages(self):
        """``(RecoveredMessage, decoded ROS message object)`` pairs, decoded with mcap_ros2."""
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders = {}
        for message in self.messages:
            channel = next(c for c in self.channels.values() if c.topic == message.topic)
            decoder = decoders.get(channel.id)
            if decoder is None:
                decoder = decoders[channel.id] = factory.decoder_for(
                    channel.message_encoding, self.schemas[channel.schema_id])
            yield message, decoder(message.data)


def recover_messages(path):
    """Read ``path`` (an .mcap file) as far as it is readable; returns a ``RecoveredBag``."""
    path = Path(path)
    bag = RecoveredBag(path=path, closed=False)
    try:
        with path.open("rb") as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    channel = bag.channels.get(record.channel_id)
                    if channel is None:
                        continue  # a channel record is always written before its messages
                    schema = bag.schemas.get(channel.schema_id)
                    bag.messages.append(RecoveredMessage(
                        channel.topic, schema.name if schema else "", record.log_time,
                        record.publish_time, bytes(record.data)))
                elif isinstance(record, Channel):
                    bag.channels[record.id] = record
                elif isinstance(record, Schema):
                    bag.schemas[record.id] = record
                elif isinstance(record, Metadata):
                    bag.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    bag.closed = True
    except (McapError, ValueError, EOFError, OSError) as error:
        # A torn record at the end of an unclosed file; everything before it was kept.
        bag.closed = False
        bag.error = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
    if not bag.closed and not bag.error:
        bag.error = "no footer"
    return bag
