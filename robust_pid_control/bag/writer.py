"""``BagWriter``: a rosbag2 (Jazzy) bag directory with one MCAP file, written without ROS.

Layout, as ``ros2 bag record -s mcap`` writes it::

    <directory>/<name>/<name>_0.mcap      profile "ros2", schemas "ros2msg", messages "cdr"
    <directory>/<name>/metadata.yaml      rosbag2_bagfile_information, version 9

Chunks are zstd-compressed by default (``compression``: zstd, lz4 or none), as ``ros2 bag record
-s mcap --storage-preset-profile zstd_fast`` writes them: the compression is inside the MCAP
file, so every MCAP reader (mcap, rosbags, rosbag2, Foxglove, PlotJuggler) reads the bag as it
is, and metadata.yaml keeps ``compression_format`` and ``compression_mode`` empty as rosbag2
does for storage-plugin compression (those two name rosbag2's own file/message compression,
which would make readers expect a ``.mcap.zstd`` file or compressed messages).

Each channel carries rosbag2's channel metadata (``offered_qos_profiles`` as a YAML string,
``topic_type_hash``), and at close the bag information is also stored in an MCAP metadata record
named ``rosbag2`` (key ``serialized_metadata``), as rosbag2's MCAP plugin does.

Crash safety: messages collect in the current chunk in memory; the moment a chunk is complete
it is written and flushed to the OS, so after SIGKILL everything up to the last complete chunk
is readable (see ``robust_pid_control.bag.recovery``). A failed write (disk full, I/O error)
raises ``BagError`` naming the file and the bag is marked failed; it is never silently truncated.
"""

import importlib
import shutil
from pathlib import Path

import yaml
from mcap import __version__ as mcap_version
from mcap.writer import CompressionType, Writer

from robust_pid_control.bag.definitions import SCHEMA_ENCODING, message_definition, type_description_hash

PROFILE = "ros2"
LIBRARY = f"robust_pid_control.bag (mcap-python {mcap_version})"
MESSAGE_ENCODING = "cdr"
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
# libmcap's default chunk size, which rosbag2's MCAP plugin keeps (768 KiB).
DEFAULT_CHUNK_SIZE = 786432
# rosbag2's MCAP plugin writes uncompressed chunks unless a storage preset asks otherwise; a
# 2 kHz loop's bag is ~6x smaller with zstd for a few µs of CPU per step (docs/benchmarks.md).
DEFAULT_COMPRESSION = "zstd"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
# The Python package each compression needs, and how to install it (the mcap writer imports it).
COMPRESSION_PACKAGES = {"zstd": ("zstandard", "zstandard", "python3-zstandard"),
                        "lz4": ("lz4.frame", "lz4", "python3-lz4")}
# RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE_DURATION = {"sec": 9223372036, "nsec": 854775807}
UNSPECIFIED_DURATION = {"sec": 0, "nsec": 0}


class BagError(RuntimeError):
    """The bag cannot be created or written; the message names the path."""


class BagExistsError(BagError):
    """The bag directory already exists and overwriting was not allowed."""


def compression_problem(compression):
    """Why ``compression`` cannot be used here (one line without the parameter's name), or ""."""
    if compression not in COMPRESSIONS:
        return f"must be one of {', '.join(COMPRESSIONS)}"
    if compression in COMPRESSION_PACKAGES:
        module, package, apt = COMPRESSION_PACKAGES[compression]
        try:
            importlib.import_module(module)  # what the mcap writer imports for it
        except ImportError as error:
            return (f"needs the Python package {package}, which cannot be imported ({error}): pip install "
                    f"{package}, or apt install {apt}; or choose none")
    return ""


def offered_qos(reliability="reliable", durability="volatile", history="keep_last", depth=10,
                deadline=UNSPECIFIED_DURATION, lifespan=UNSPECIFIED_DURATION, liveliness="automatic",
                liveliness_lease_duration=UNSPECIFIED_DURATION, avoid_ros_namespace_conventions=False):
    """One offered QoS profile in rosbag2's version-9 form (policies as lower-case names)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(deadline),
        "lifespan": dict(lifespan),
        "liveliness": liveliness,
        "liveliness_lease_duration": dict(liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


class _IndentedDumper(yaml.SafeDumper):
    """Indents sequences under their key, as yaml-cpp (rosbag2) does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def dump_yaml(data):
    """Block-style YAML in rosbag2's key order and indentation."""
    return yaml.dump(data, Dumper=_IndentedDumper, sort_keys=False, default_flow_style=False)


def dump_qos_profiles(profiles):
    """The ``offered_qos_profiles`` channel-metadata string (a YAML sequence, like yaml-cpp's Dump)."""
    return dump_yaml(list(profiles)).rstrip("\n")


class _ChunkFlushingFile:
    """The MCAP file: records whether anything was written since the last flush.

    The MCAP writer only writes to its stream when a chunk is complete (or for header, metadata
    and summary), so flushing whenever something was written pushes each chunk to the OS at once.
    """

    def __init__(self, path):
        self.path = path
        self._file = open(path, "xb")  # closed by BagWriter.close
        self.pending = False

    def write(self, data):
        self._file.write(data)
        self.pending = True
        return len(data)

    def tell(self):
        return self._file.tell()

    def flush(self):
        self._file.flush()
        self.pending = False

    def close(self):
        self._file.close()


class _TopicInfo:
    """What metadata.yaml says about one topic."""

    __slots__ = ("channel_id", "message_count", "name", "qos_profiles", "type_hash", "type_name")

    def __init__(self, name, type_name, channel_id, qos_profiles, type_hash):
        self.name = name
        self.type_name = type_name
        self.channel_id = channel_id
        self.qos_profiles = qos_profiles
        self.type_hash = type_hash
        self.message_count = 0


def _prepare_bag_directory(bag_path, overwrite):
    """Create ``bag_path`` (and its parents); refuse an existing one unless ``overwrite``."""
    if bag_path.exists() or bag_path.is_symlink():
        if not overwrite:
            raise BagExistsError(f"bag {bag_path} already exists (choose another name or allow overwrite)")
        if not bag_path.is_dir() or not all(
                entry.name == METADATA_FILE or entry.suffix == ".mcap" for entry in bag_path.iterdir()):
            # overwrite replaces a bag, never an arbitrary directory or file.
            raise BagError(f"cannot overwrite {bag_path}: it is not a bag directory")
        shutil.rmtree(bag_path)
    try:
        bag_path.mkdir(parents=True)
    except OSError as error:
        raise BagError(f"cannot create bag directory {bag_path}: {error.strerror or error}") from None


class BagWriter:
    """Writes one rosbag2 bag directory ``<directory>/<name>/`` (storage mcap, cdr messages)."""

    def __init__(self, directory, name, *, chunk_size=DEFAULT_CHUNK_SIZE, compression=DEFAULT_COMPRESSION,
                 overwrite=False, custom_data=None):
        problem = compression_problem(compression)
        if problem:
            raise ValueError(f"compression {compression!r}: {problem}")
        if int(chunk_size) <= 0:
            raise ValueError(f"chunk_size {chunk_size!r} must be a positive number of bytes")
        if not name or "/" in name or name in (".", ".."):
            raise BagError(f"bag name {name!r} must be a non-empty file name without '/'")
        self.path = Path(directory) / name
        self.file_name = f"{name}_0.mcap"
        self.mcap_path = self.path / self.file_name
        self.custom_data = dict(custom_data or {})
        self._compression = compression
        self._topics = {}
        self._schema_ids = {}
        self._start_ns = None
        self._end_ns = None
        self._message_count = 0
        self._closed = False
        self._failed = None
        _prepare_bag_directory(self.path, overwrite)
        try:
            self._file = _ChunkFlushingFile(self.mcap_path)
        except OSError as error:
            raise BagError(f"cannot create {self.mcap_path}: {error.strerror or error}") from None
        self._writer = Writer(self._file, chunk_size=int(chunk_size), compression=COMPRESSIONS[compression])
        self._guarded(self._writer.start, PROFILE, LIBRARY)

    @property
    def closed(self):
        return self._closed

    @property
    def message_count(self):
        return self._message_count

    def _guarded(self, operation, *args):
        """Run one MCAP writer call; an OS error fails the bag with a BagError naming the file."""
        if self._failed is not None:
            raise BagError(self._failed)
        if self._closed:
            raise BagError(f"bag {self.path} is closed")
        try:
            result = operation(*args)
            if self._file.pending:
                self._file.flush()
            return result
        except OSError as error:
            self._failed = f"writing {self.mcap_path} failed: {error.strerror or error}"
            raise BagError(self._failed) from None

    def add_topic(self, topic, type_name, qos_profiles=None, definition=None):
        """Register ``topic`` (type ``pkg/msg/Type``); returns its MCAP channel id.

        ``qos_profiles``: the publishers' offered profiles (``offered_qos`` dicts); default one
        reliable, volatile profile. ``definition``: the ros2msg text, default from definitions.
        """
        if topic in self._topics:
            info = self._topics[topic]
            if info.type_name != type_name:
                raise BagError(f"topic {topic} is already in {self.path} with type {info.type_name}")
            return info.channel_id
        profiles = [offered_qos()] if qos_profiles is None else [dict(p) for p in qos_profiles]
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            text = message_definition(type_name) if definition is None else definition
            schema_id = self._guarded(self._writer.register_schema, type_name, SCHEMA_ENCODING,
                                      text.encode("utf-8"))
            self._schema_ids[type_name] = schema_id
        type_hash = type_description_hash(type_name)
        metadata = {"offered_qos_profiles": dump_qos_profiles(profiles), "topic_type_hash": type_hash}
        channel_id = self._guarded(self._writer.register_channel, topic, MESSAGE_ENCODING, schema_id,
                                   metadata)
        self._topics[topic] = _TopicInfo(topic, type_name, channel_id, profiles, type_hash)
        return channel_id

    def write(self, topic, serialized_cdr, log_time_ns, publish_time_ns):
        """Append one CDR message of a registered topic (times in ns; log time = receive time)."""
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f"topic {topic} was not added to {self.path}")
        self._guarded(self._writer.add_message, info.channel_id, log_time_ns, serialized_cdr,
                      publish_time_ns, info.message_count)
        info.message_count += 1
        self._message_count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def add_metadata(self, name, data):
        """Write an MCAP metadata record ``name`` holding ``data`` (str -> str)."""
        clean = {str(key): str(value) for key, value in data.items()}
        self._guarded(self._writer.add_metadata, name, clean)

    def bag_information(self):
        """The ``rosbag2_bagfile_information`` mapping of metadata.yaml (version 9)."""
        start = self._start_ns or 0
        duration = 0 if self._start_ns is None else self._end_ns - self._start_ns
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": info.name,
                        "type": info.type_name,
                        "serialization_format": MESSAGE_ENCODING,
                        "offered_qos_profiles": info.qos_profiles,
                        "type_description_hash": info.type_hash,
                    },
                    "message_count": info.message_count,
                }
                for info in self._topics.values()
            ],
            # Chunk compression lives inside the MCAP file (rosbag2 leaves these empty for it too);
            # they name rosbag2's own file/message compression, which these bags do not use.
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [
                {
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self._message_count,
                },
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self):
        """Write the summary and metadata.yaml; idempotent. A failed bag is closed as-is."""
        if self._closed:
            return
        if self._failed is not None:
            self._closed = True
            self._close_file_quietly()
            raise BagError(f"{self._failed}; {self.path} was left without summary")
        information = self.bag_information()
        serialized = dump_yaml(information)
        self._guarded(self._writer.add_metadata, "rosbag2", {"serialized_metadata": serialized})
        self._guarded(self._writer.finish)
        self._closed = True
        try:
            self._file.close()
            temporary = self.path / f"{METADATA_FILE}.tmp"
            temporary.write_text(dump_yaml({"rosbag2_bagfile_information": information}), encoding="utf-8")
            temporary.replace(self.path / METADATA_FILE)
        except OSError as error:
            raise BagError(f"finalizing {self.path} failed: {error.strerror or error}") from None

    def _close_file_quietly(self):
        try:
            self._file.close()
        except OSError:
            pass  # the bag already failed; its first error is the one reported

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()
