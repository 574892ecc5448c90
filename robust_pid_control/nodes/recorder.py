"""``recorder`` node: records topics, as received (serialized CDR), to a rosbag2 MCAP bag.

Subscribes at construction to every requested topic whose type is known — from the graph, or
from ``interface.topic_type`` for the loop's topics (in any namespace), so it can start before their publishers —
and logs ``recording N topics to <path>`` once ready. Topics that appear later are picked up by
a timer that re-reads the graph.

The subscriptions live on a hidden helper node (``_recorder_reader``) that no executor spins: a
steady timer takes every waiting message of every topic each ``POLL_PERIOD_S`` and writes them
in the order DDS received them. One wake-up per poll instead of one per message is what keeps
the recorder from slowing the 2 kHz loop it records (8,000 messages/s; see docs/benchmarks.md).
Messages are never deserialized. Log time (``log_time``):

* ``receive`` (default): the DDS receive time of each message — system time, or under
  ``use_sim_time`` the latest /clock value received before the message (what the node's ROS
  clock read at that instant);
* ``stamp``: the message's own ``header.stamp``; a message without one gets the latest stamp
  recorded before it. In a lockstep loop that is the sim time at which the message was made,
  exactly and whatever order DDS delivers the topics in; /clock is then not needed at all (one
  reader and 2,000 messages a second fewer in the 2 kHz loop: ``experiment`` records that way).

Publish time is ``header.stamp`` read from the CDR bytes for types that start with a
std_msgs/Header (or Clock), else the log time.

Each tick is recorded once: arm_sim republishes a state while it waits for its answer (13-24
copies of t = 0 while the loop starts), and the controller answers a repeat with its cached
command, so on the per-tick loop topics (``TICK_NAMES``, in any namespace) a message with the
same stamp and the same bytes as the one recorded before it on that topic is not written. The
copies left out per topic are logged at close and stated in metadata.yaml's ``custom_data``
(``REPEATS_KEY``); a message with a repeated stamp but other content is recorded.
The latest ``/robust_pid_control/config`` JSON of every node goes into an MCAP metadata record
named ``robust_pid_control`` when the bag is closed (SIGINT/SIGTERM -> ``close()``, exit 0).
"""

import importlib
import json
import sys
import time
from dataclasses import dataclass, replace
from operator import itemgetter

from robust_pid_control import interface
from robust_pid_control.bag.messages import header_stamp_ns, string_from_cdr
from robust_pid_control.bag.writer import (
    COMPRESSIONS,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_COMPRESSION,
    BagError,
    BagExistsError,
    BagWriter,
    compression_problem,
    offered_qos,
)
from robust_pid_control.nodes.runtime import ParameterError, run_node
from robust_pid_control.nodes.subscribers import reader_node_name

NODE_NAME = "recorder"
CONFIG_METADATA_NAME = "robust_pid_control"
# Relative: resolved in the recorder's namespace, so `-r __ns:=/arm1` records /arm1's loop.
DEFAULT_TOPICS = tuple(interface.relative_name(name) for name in interface.LOOP_NAMES)
# Deep enough that a 2 kHz burst waits in the reader history instead of being dropped.
DEFAULT_QUEUE_DEPTH = 10000
DISCOVERY_PERIOD_S = 0.5
# How often the waiting messages are taken: the bag lags the topics by about this much.
POLL_PERIOD_S = 0.005
# At shutdown, time allowed for writing messages already received but not yet handled.
DRAIN_BUDGET_S = 5.0
MIN_CHUNK_SIZE = 1024
# One message per control tick: a repeat of the last recorded one (same stamp, same bytes) is dropped.
TICK_NAMES = (interface.JOINT_STATES, interface.JOINT_COMMAND, interface.INTERNALS, interface.CLOCK)
REPEATS_KEY = "robust_pid_control/repeats_not_recorded"

HELP = f"""usage: recorder [--ros-args -p NAME:=VALUE ...]

Records topics to a rosbag2 bag directory (storage mcap, serialization cdr).

parameters:
  topics            string[]  topics to record (default: the loop's {", ".join(DEFAULT_TOPICS)})
  output_directory  string    where the bag directory is created (default ".")
  bag_name          string    bag directory name (default rosbag2_YYYY_MM_DD-HH_MM_SS, like ros2 bag)
  chunk_size        int       MCAP chunk size in bytes, >= {MIN_CHUNK_SIZE} (default {DEFAULT_CHUNK_SIZE},
                              rosbag2's); a chunk reaches the disk as soon as it is full
  compression       string    chunk compression: zstd, lz4, none (default zstd; none: uncompressed,
                              rosbag2's default); every MCAP reader reads all three
  overwrite         bool      replace an existing bag of the same name (default false)
  queue_depth       int       subscription history depth (default {DEFAULT_QUEUE_DEPTH})
  log_time          string    receive (the receive time; sim time from /clock under use_sim_time) or
                              stamp (each message's header.stamp; the latest one for messages without)
  use_sim_time      bool      log times in sim time, from /clock (default false; fixed at start-up)
"""
LOG_TIMES = ("receive", "stamp")

# name: (default, description); declared read-only at start-up.
PARAMETERS = {
    "topics": (list(DEFAULT_TOPICS), "topics to record"),
    "output_directory": (".", "directory in which the bag directory is created"),
    "bag_name": ("", "bag directory name; empty: rosbag2_YYYY_MM_DD-HH_MM_SS"),
    "chunk_size": (DEFAULT_CHUNK_SIZE, "MCAP chunk size in bytes"),
    "compression": (DEFAULT_COMPRESSION, f"MCAP chunk compression: {', '.join(COMPRESSIONS)} (none: uncompressed)"),
    "overwrite": (False, "replace an existing bag of the same name"),
    "queue_depth": (DEFAULT_QUEUE_DEPTH, "subscription history depth"),
    "log_time": ("receive", "log times: receive (receive time, /clock under use_sim_time) or stamp (header.stamp)"),
}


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
    log_time: str = "receive"


def default_bag_name(now=None):
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in local time, the name ``ros2 bag record`` picks."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def validate_config(values):
    """Check raw parameter values (a dict); returns a RecorderConfig or raises ParameterError."""
    topics = values["topics"]
    if not topics or not all(isinstance(t, str) and t and " " not in t for t in topics):
        raise ParameterError(f"topics={list(topics)!r}: must be a non-empty list of topic names such as "
                             "/joint_states or joint_states (relative: in the recorder's namespace)")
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
    problem = compression_problem(compression)
    if problem:
        raise ParameterError(f"compression={compression!r}: {problem}")
    depth = values["queue_depth"]
    if depth < 1:
        raise ParameterError(f"queue_depth={depth}: must be at least 1")
    log_time = values["log_time"]
    if log_time not in LOG_TIMES:
        raise ParameterError(f"log_time={log_time!r}: must be one of {', '.join(LOG_TIMES)}")
    return RecorderConfig(tuple(dict.fromkeys(topics)), directory, bag_name, chunk_size, compression,
                          bool(values["overwrite"]), depth, log_time)


def message_class(type_name):
    """The Python class of ``pkg/msg/Type`` (imported from the installed message package)."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def starts_with_header(msg_class):
    """True when the type's first field is a std_msgs/Header or, like rosgraph_msgs/Clock, a
    builtin_interfaces/Time: either way a stamp at CDR offset 4."""
    field_types = list(msg_class.get_fields_and_field_types().values())
    return bool(field_types) and field_types[0] in ("std_msgs/Header", "builtin_interfaces/Time")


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
    """One subscribed topic: its subscription and what the hot path needs."""

    __slots__ = ("has_header", "in_bag", "is_clock", "is_config", "is_tick", "last", "name", "qos", "record",
                 "repeats", "subscription", "type_name")

    def __init__(self, name, type_name, has_header, record=True):
        self.name = name
        self.type_name = type_name
        self.has_header = has_header
        self.is_clock = name == interface.CLOCK_TOPIC
        self.is_config = interface.loop_name(name) == interface.CONFIG  # in any namespace
        self.record = record  # False: /clock, read only to time the others under sim time
        self.is_tick = has_header and interface.loop_name(name) in TICK_NAMES
        self.last = (None, b"")  # (stamp, bytes) of the last message written
        self.repeats = 0  # messages not written: repeats of the last one (is_tick only)
        self.subscription = None
        self.qos = None
        self.in_bag = False


def take_waiting(topic, into, limit):
    """Append ``(received_ns, topic, raw bytes)`` for up to ``limit`` messages waiting in the
    topic's reader history to the list ``into``; returns how many were taken."""
    subscription = topic.subscription
    handle, msg_type = subscription.handle, subscription.msg_type
    taken = 0
    with handle:
        while taken < limit:
            message = handle.take_message(msg_type, True)
            if message is None:
                break
            data, info = message
            into.append((info["received_timestamp"], topic, data))
            taken += 1
    return taken


def _make_node_class():
    """Build the Node subclass lazily so importing this module needs no rclpy (e.g. for --help)."""
    from rclpy.clock import Clock, ClockType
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
            self._from_stamps = self.config.log_time == "stamp"
            self._sim_time = self.get_parameter("use_sim_time").value and not self._from_stamps
            if self.get_parameter("use_sim_time").value:
                # Log times come from the /clock messages this node takes itself (_poll). rclpy's
                # own /clock subscription would only wake the executor 2,000 times a second in
                # the loop: about half the recorder's CPU (docs/benchmarks.md). ``_time_source``
                # is rclpy's (Humble to Rolling); without it the subscription only costs speed.
                time_source = getattr(self, "_time_source", None)
                if time_source is not None:
                    time_source.detach_node()
            self.add_on_set_parameters_callback(_use_sim_time_is_fixed)
            # The latest /clock value taken (the ROS clock reads 0 before one), or with log_time
            # stamp the latest stamp recorded.
            self._sim_now_ns = 0
            self._topics = {}
            self._latest_config = {}
            self._unrecordable = set()  # topics whose type is not installed (warned once)
            self._closed = False
            self._ready = False  # True once the "recording N topics" line is out
            # Not spun: its subscriptions are emptied by _poll. Own arguments only, so that a
            # global use_sim_time:=true does not give it a /clock subscription of its own.
            self._reader = Node(reader_node_name(self.get_name()), namespace=self.get_namespace(), context=self.context,
                                use_global_arguments=False, enable_rosout=False, start_parameter_services=False)
            self._subscribe_available()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(DISCOVERY_PERIOD_S, self._subscribe_available, clock=steady)
            self.create_timer(POLL_PERIOD_S, self._poll, clock=steady)
            recorded = sum(topic.record for topic in self._topics.values())
            self.get_logger().info(f"recording {recorded} topics to {self._bag.path}")
            self._ready = True

        # -- configuration -------------------------------------------------------------------

        def _read_parameters(self):
            from rcl_interfaces.msg import ParameterDescriptor
            from rclpy.exceptions import InvalidParameterTypeException

            from robust_pid_control.nodes.parameters import refuse_unknown_overrides

            values = {}
            for name, (default, description) in PARAMETERS.items():
                descriptor = ParameterDescriptor(description=description, read_only=True)
                try:
                    values[name] = self.declare_parameter(name, default, descriptor).value
                except InvalidParameterTypeException as error:
                    raise ParameterError(f"{name}: {error}; default is {default!r}") from None
            refuse_unknown_overrides(self, PARAMETERS)
            config = validate_config(values)
            try:  # fully qualified, as the graph and the bag name them (namespace and remaps applied)
                topics = tuple(dict.fromkeys(self.resolve_topic_name(name) for name in config.topics))
            except Exception as error:  # rcl rejects an invalid topic name
                raise ParameterError(f"topics={list(config.topics)!r}: {error}") from None
            return replace(config, topics=topics)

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
            wanted = list(self.config.topics)
            if self._sim_time and interface.CLOCK_TOPIC not in wanted:
                wanted.append(interface.CLOCK_TOPIC)  # read for the log times, not recorded
            for name in wanted:
                types = graph.get(name) or [interface.topic_type(name)]
                type_name = types[0]
                topic = self._topics.get(name)
                if topic is None and type_name is not None and name not in self._unrecordable:
                    self._subscribe(name, type_name, record=name in self.config.topics)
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
                reliable, latched = True, interface.is_latched(name)
            return QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.config.queue_depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

        def _subscribe(self, name, type_name, record=True):
            try:
                msg_class = message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"cannot record {name}: message type {type_name} is not installed")
                self._unrecordable.add(name)
                return
            topic = _Topic(name, type_name, starts_with_header(msg_class), record)
            topic.qos = self._requested_qos(name)
            topic.subscription = self._create_reader(topic)
            self._topics[name] = topic
            if self._ready and record:
                self.get_logger().info(f"recording {name} ({type_name})")

        def _create_reader(self, topic):
            # The callback never runs: no executor spins the reader node.
            return self._reader.create_subscription(message_class(topic.type_name), topic.name, _never_called,
                                                    topic.qos, raw=True)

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
                self._poll()  # what the old subscription holds goes to the bag first
                self._reader.destroy_subscription(topic.subscription)
                topic.qos = wanted
                topic.subscription = self._create_reader(topic)

        # -- hot path ------------------------------------------------------------------------

        def _poll(self, limit=None):
            """Write every message waiting in the subscriptions, in receive order; how many."""
            if self._closed:
                return 0
            batch = []
            limit = limit or self.config.queue_depth
            for topic in self._topics.values():
                take_waiting(topic, batch, limit)
            batch.sort(key=itemgetter(0))
            bag, sim_time, from_stamps = self._bag, self._sim_time, self._from_stamps
            for received_ns, topic, data in batch:
                stamp_ns = header_stamp_ns(data) if topic.has_header else None
                if topic.is_clock and sim_time:
                    self._sim_now_ns = stamp_ns
                if not topic.record:
                    continue
                if topic.is_tick:
                    if topic.last[0] == stamp_ns and topic.last[1] == data:
                        topic.repeats += 1
                        continue
                    topic.last = (stamp_ns, data)
                if from_stamps:
                    if stamp_ns is not None and stamp_ns > self._sim_now_ns:
                        self._sim_now_ns = stamp_ns
                    log_time = self._sim_now_ns if stamp_ns is None else stamp_ns
                else:
                    log_time = self._sim_now_ns if sim_time else received_ns
                try:
                    if not topic.in_bag:
                        self._add_to_bag(topic)
                    bag.write(topic.name, data, log_time, log_time if stamp_ns is None else stamp_ns)
                except BagError as error:
                    self.get_logger().error(str(error))
                    self.exit_code = 1
                    self.finished = True
                    self._closed = True
                    return len(batch)
                if topic.is_config:
                    self._remember_config(data)
            return len(batch)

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
            while time.monotonic() < deadline and self._poll(limit=1000):
                pass

        def close(self):
            """Finalize the bag (config metadata, summary, metadata.yaml). Safe to call twice."""
            if self._bag.closed:
                return
            self._drain()
            self._closed = True
            repeats = {topic.name: topic.repeats for topic in self._topics.values() if topic.is_tick and topic.record}
            if repeats:
                self._bag.custom_data[REPEATS_KEY] = json.dumps(repeats)
            try:
                if self._latest_config:
                    self._bag.add_metadata(CONFIG_METADATA_NAME, self._latest_config)
                self._bag.close()
            except BagError as error:
                self.get_logger().error(str(error))
                return
            dropped = ", ".join(f"{name} {count}" for name, count in repeats.items() if count)
            self.get_logger().info(f"closed {self._bag.path} ({self._bag.message_count} messages; "
                                   f"repeats of a tick not recorded: {dropped or 'none'})")

        def destroy_node(self):
            self._reader.destroy_node()
            super().destroy_node()

    return Recorder


def _use_sim_time_is_fixed(parameters):
    from rcl_interfaces.msg import SetParametersResult

    if any(parameter.name == "use_sim_time" for parameter in parameters):
        return SetParametersResult(successful=False, reason="use_sim_time is fixed when the recorder starts "
                                   "(it decides how log times are taken); restart the recorder to change it")
    return SetParametersResult(successful=True)


def _never_called(_message):
    raise AssertionError("the recorder's reader node is never spun")


def make_recorder():
    """Create the recorder node (rclpy must be initialized)."""
    return _make_node_class()()


def main(args=None):
    """Console entry point ``recorder``."""
    return run_node(NODE_NAME, make_recorder, args=args, help_text=HELP, fast_executor=True)


if __name__ == "__main__":
    sys.exit(main())
