"""``recorder`` node: records topics, as received (serialized CDR), to a rosbag2 MCAP bag.

Subscribes at construction to every requested topic whose type is known — from the graph, or
from ``interface.TOPIC_TYPES`` for the loop's topics, so it can start before their publishers —
and logs ``recording N topics to <path>`` once ready. Topics that appear later are picked up by
a timer that re-reads the graph. Messages are taken raw (no deserialization on the hot path);
log time is the node clock (sim time under ``use_sim_time``), publish time is ``header.stamp``
read from the CDR bytes for types that start with a std_msgs/Header, else the log time.
The latest ``/robust_pid_control/config`` JSON of every node goes into an MCAP metadata record
named ``robust_pid_control`` when the bag is closed (SIGINT/SIGTERM -> ``close()``, exit 0).
"""

import importlib
import json
import sys
import time
from dataclasses import dataclass

from robust_pid_control import interface
from robust_pid_control.bag.messages import header_stamp_ns, string_from_cdr
from robust_pid_control.bag.writer import (
    COMPRESSIONS,
    DEFAULT_CHUNK_SIZE,
    BagError,
    BagExistsError,
    BagWriter,
    offered_qos,
)
from robust_pid_control.nodes.runtime import ParameterError, run_node

NODE_NAME = "recorder"
CONFIG_METADATA_NAME = "robust_pid_control"
DEFAULT_TOPICS = (
    interface.JOINT_STATES_TOPIC,
    interface.JOINT_COMMAND_TOPIC,
    interface.TRAJECTORY_TOPIC,
    interface.INTERNALS_TOPIC,
    interface.CONFIG_TOPIC,
    interface.CLOCK_TOPIC,
)
# Deep enough that a 2 kHz burst waits in the reader history instead of being dropped.
DEFAULT_QUEUE_DEPTH = 10000
DISCOVERY_PERIOD_S = 0.5
# At shutdown, time allowed for writing messages already received but not yet handled.
DRAIN_BUDGET_S = 5.0
# Messages handled per executor callback before other topics get their turn.
TAKE_BATCH = 256
MIN_CHUNK_SIZE = 1024

HELP = f"""usage: recorder [--ros-args -p NAME:=VALUE ...]

Records topics to a rosbag2 bag directory (storage mcap, serialization cdr).

parameters:
  topics            string[]  topics to record (default: the loop's {", ".join(DEFAULT_TOPICS)})
  output_directory  string    where the bag directory is created (default ".")
  bag_name          string    bag directory name (default rosbag2_YYYY_MM_DD-HH_MM_SS, like ros2 bag)
  chunk_size        int       MCAP chunk size in bytes, >= {MIN_CHUNK_SIZE} (default {DEFAULT_CHUNK_SIZE},
                              rosbag2's); a chunk reaches the disk as soon as it is full
  compression       string    chunk compression: none (rosbag2's default), zstd or lz4
  overwrite         bool      replace an existing bag of the same name (default false)
  queue_depth       int       subscription history depth (default {DEFAULT_QUEUE_DEPTH})
"""


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's validated parameters."""

    topics: tuple
    output_directory: str
    bag_name: str
    chunk_size: int
    compression: str
    overwrite: bool
    queue_depth: int


def default_bag_name(now=None):
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in local time, the name ``ros2 bag record`` picks."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def validate_config(values):
    """Check raw parameter values (a dict); returns a RecorderConfig or raises ParameterError."""
    topics = values["topics"]
    if not topics or not all(isinstance(t, str) and t.startswith("/") and " " not in t for t in topics):
        raise ParameterError(f"topics={list(topics)!r}: must be a non-empty list of absolute topic "
                             "names such as /joint_states")
    directory = values["output_directory"]
    if not directory:
        raise ParameterError(f"output_directory={directory!r}: must be a non-empty path")
    bag_name = values["bag_name"] or default_bag_name()
    if "/" in bag_name or bag_name in (".", ".."):
        raise ParameterError(f"bag_name={bag_name!r}: must be a directory name without '/'")
    chunk_size = values["chunk_size"]
    if chunk_size < MIN_CHUNK_SIZE:
        raise ParameterError(f"chunk_size={chunk_size}: must be at least {MIN_CHUNK_SIZE} bytes")
    compression = values["compression"]
    if compression not in COMPRESSIONS:
        raise ParameterError(f"compression={compression!r}: must be one of {', '.join(COMPRESSIONS)}")
    depth = values["queue_depth"]
    if depth < 1:
        raise ParameterError(f"queue_depth={depth}: must be at least 1")
    return RecorderConfig(tuple(dict.fromkeys(topics)), directory, bag_name, chunk_size, compression,
                          bool(values["overwrite"]), depth)


def message_class(type_name):
    """The Python class of ``pkg/msg/Type`` (imported from the installed message package)."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def starts_with_header(msg_class):
    """True when the type's first field is a std_msgs/Header (its stamp is at CDR offset 4)."""
    field_types = list(msg_class.get_fields_and_field_types().values())
    return bool(field_types) and field_types[0] == "std_msgs/Header"


def qos_to_bag(profile):
    """An rclpy QoSProfile as rosbag2's version-9 offered-QoS dict."""
    def duration(value):
        sec, nsec = divmod(value.nanoseconds, 1_000_000_000)
        return {"sec": sec, "nsec": nsec}

    def policy_name(policy):
        return policy.name.lower()

    return offered_qos(
        reliability=policy_name(profile.reliability), durability=policy_name(profile.durability),
        history=policy_name(profile.history), depth=profile.depth, deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan), liveliness=policy_name(profile.liveliness),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


class _Topic:
    """One recorded topic: its subscription and what the hot path needs."""

    __slots__ = ("has_header", "in_bag", "name", "qos", "subscription", "type_name", "write")

    def __init__(self, name, type_name, has_header):
        self.name = name
        self.type_name = type_name
        self.has_header = has_header
        self.subscription = None
        self.qos = None
        self.in_bag = False
        self.write = None  # writes one raw message to the bag (set with the subscription)


def _make_node_class():
    """Build the Node subclass lazily so importing this module needs no rclpy (e.g. for --help)."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    class Recorder(Node):
        """Records the configured topics to one bag; ``close()`` finalizes it."""

        def __init__(self):
            super().__init__(NODE_NAME)
            self.finished = False
            self.exit_code = 0
            self.config = self._read_parameters()
            self._bag = self._open_bag()
            self._topics = {}
            self._latest_config = {}
            self._unrecordable = set()  # topics whose type is not installed (warned once)
            self._closed = False
            self._ready = False  # True once the "recording N topics" line is out
            self._subscribe_available()
            self._timer = self.create_timer(DISCOVERY_PERIOD_S, self._subscribe_available)
            self.get_logger().info(f"recording {len(self._topics)} topics to {self._bag.path}")
            self._ready = True

        # -- configuration -------------------------------------------------------------------

        def _read_parameters(self):
            from rcl_interfaces.msg import ParameterDescriptor
            from rclpy.exceptions import InvalidParameterTypeException

            defaults = {
                "topics": (list(DEFAULT_TOPICS), "topics to record"),
                "output_directory": (".", "directory in which the bag directory is created"),
                "bag_name": ("", "bag directory name; empty: rosbag2_YYYY_MM_DD-HH_MM_SS"),
                "chunk_size": (DEFAULT_CHUNK_SIZE, "MCAP chunk size in bytes"),
                "compression": ("none", "MCAP chunk compression: none, zstd or lz4"),
                "overwrite": (False, "replace an existing bag of the same name"),
                "queue_depth": (DEFAULT_QUEUE_DEPTH, "subscription history depth"),
            }
            values = {}
            for name, (default, description) in defaults.items():
                descriptor = ParameterDescriptor(description=description, read_only=True)
                try:
                    values[name] = self.declare_parameter(name, default, descriptor).value
                except InvalidParameterTypeException as error:
                    raise ParameterError(f"{name}: {error}; default is {default!r}") from None
            return validate_config(values)

        def _open_bag(self):
            config = self.config
            try:
                return BagWriter(config.output_directory, config.bag_name, chunk_size=config.chunk_size,
                                 compression=config.compression, overwrite=config.overwrite)
            except BagExistsError as error:
                raise ParameterError(f"bag_name={config.bag_name!r}: {error}") from None
            except BagError as error:
                raise ParameterError(f"output_directory={config.output_directory!r}: {error}") from None

        # -- discovery -----------------------------------------------------------------------

        def _subscribe_available(self):
            """Subscribe to every requested topic whose type is known; re-adapt QoS to new offers."""
            graph = dict(self.get_topic_names_and_types())
            for name in self.config.topics:
                types = graph.get(name) or [interface.TOPIC_TYPES.get(name)]
                type_name = types[0]
                topic = self._topics.get(name)
                if topic is None and type_name is not None and name not in self._unrecordable:
                    self._subscribe(name, type_name)
                elif topic is not None and name in graph:
                    self._adapt_qos(topic)

        def _requested_qos(self, name):
            """QoS that connects to every current publisher (rosbag2's rule), or the loop's."""
            offers = [info.qos_profile for info in self.get_publishers_info_by_topic(name)]
            if offers:
                reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
                latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
            else:
                # No publisher yet: the loop's publishers are reliable, latched ones transient-local.
                reliable, latched = True, name in interface.LATCHED_TOPICS
            return QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.config.queue_depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

        def _subscribe(self, name, type_name):
            try:
                msg_class = message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"cannot record {name}: message type {type_name} is not installed")
                self._unrecordable.add(name)
                return
            topic = _Topic(name, type_name, starts_with_header(msg_class))
            topic.qos = self._requested_qos(name)
            topic.subscription = self.create_subscription(
                msg_class, name, self._callback_for(topic), topic.qos, raw=True)
            self._topics[name] = topic
            if self._ready:
                self.get_logger().info(f"recording {name} ({type_name})")

        def _adapt_qos(self, topic):
            """Re-subscribe when a publisher appeared that the current QoS cannot connect to."""
            wanted = self._requested_qos(topic.name)
            if (wanted.reliability, wanted.durability) == (topic.qos.reliability, topic.qos.durability):
                return
            incompatible = any(
                (topic.qos.reliability == ReliabilityPolicy.RELIABLE
                 and info.qos_profile.reliability != ReliabilityPolicy.RELIABLE)
                or (topic.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL)
                for info in self.get_publishers_info_by_topic(topic.name))
            if incompatible:
                self.get_logger().warning(f"re-subscribing to {topic.name} to match its publishers' QoS")
                self.destroy_subscription(topic.subscription)
                topic.qos = wanted
                topic.subscription = self.create_subscription(
                    message_class(topic.type_name), topic.name, self._callback_for(topic), wanted, raw=True)

        # -- hot path ------------------------------------------------------------------------

        def _callback_for(self, topic):
            bag = self._bag
            clock = self.get_clock()
            is_config = topic.name == interface.CONFIG_TOPIC

            def write_one(data, log_time=None):
                if log_time is None:
                    log_time = clock.now().nanoseconds
                publish_time = header_stamp_ns(data) if topic.has_header else log_time
                try:
                    if not topic.in_bag:
                        self._add_to_bag(topic)
                    bag.write(topic.name, data, log_time, publish_time)
                except BagError as error:
                    self.get_logger().error(str(error))
                    self.exit_code = 1
                    self.finished = True
                    self._closed = True
                    return
                if is_config:
                    self._remember_config(data)

            def on_message(data):
                # One executor wake-up costs far more than a take: empty the queue in batches.
                if self._closed:
                    return
                # One receive time per batch: under sim time the clock cannot move during this
                # callback anyway (the executor runs /clock's callback between ours).
                log_time = clock.now().nanoseconds
                write_one(data, log_time)
                for _ in range(TAKE_BATCH - 1):
                    if self._closed:
                        return
                    data = self._take(topic)
                    if data is None:
                        return
                    write_one(data, log_time)

            topic.write = write_one
            return on_message

        def _take(self, topic):
            """The next message waiting in ``topic``'s reader history (raw bytes), or None."""
            subscription = topic.subscription
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            return None if taken is None else taken[0]

        def _add_to_bag(self, topic):
            """Create the bag channel on the first message, when the publishers' offers are known."""
            offers = [qos_to_bag(info.qos_profile) for info in self.get_publishers_info_by_topic(topic.name)]
            self._bag.add_topic(topic.name, topic.type_name, qos_profiles=offers or [qos_to_bag(topic.qos)])
            topic.in_bag = True

        def _remember_config(self, data):
            try:
                text = string_from_cdr(data)
                node = json.loads(text).get("node", "")
            except (ValueError, AttributeError, UnicodeDecodeError):
                self.get_logger().warning(f"ignoring a malformed message on {interface.CONFIG_TOPIC}")
                return
            self._latest_config[str(node)] = text

        # -- shutdown ------------------------------------------------------------------------

        def _drain(self, budget_s=DRAIN_BUDGET_S):
            """Write what the subscriptions already received but the spin loop did not handle.

            The spin loop stops at the first signal; messages waiting in the reader history
            were delivered to us (and acknowledged), so dropping them would lose data.
            """
            deadline = time.monotonic() + budget_s
            for topic in self._topics.values():
                while time.monotonic() < deadline and not self._closed:
                    data = self._take(topic)
                    if data is None:
                        break
                    topic.write(data)

        def close(self):
            """Finalize the bag (config metadata, summary, metadata.yaml). Safe to call twice."""
            if self._bag.closed:
                return
            self._drain()
            self._closed = True
            try:
                if self._latest_config:
                    self._bag.add_metadata(CONFIG_METADATA_NAME, self._latest_config)
                self._bag.close()
            except BagError as error:
                self.get_logger().error(str(error))
                return
            self.get_logger().info(f"closed {self._bag.path} ({self._bag.message_count} messages)")

    return Recorder


def make_recorder():
    """Create the recorder node (rclpy must be initialized)."""
    return _make_node_class()()


def main(args=None):
    """Console entry point ``recorder``."""
    return run_node(NODE_NAME, make_recorder, args=args, help_text=HELP, fast_executor=True)


if __name__ == "__main__":
    sys.exit(main())
