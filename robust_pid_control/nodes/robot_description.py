"""The URDF from a topic: ``robot_description_topic`` (e.g. ``/robot_description``, std_msgs/String,
reliable + transient local, as robot_state_publisher publishes it) fills ``robot_description``
before arm_sim or the controller builds its model.

The node waits at start-up, logging every ``WAIT_LOG_PERIOD_S`` what it waits for; a stop
request (SIGINT/SIGTERM through ``runtime.run_node``'s handler) ends the wait cleanly. The first
message is taken: the model is then built from it as from the parameter (a bad URDF is the
usual one-line start-up error, exit 2).
"""

import signal
import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from robust_pid_control.nodes.runtime import ParameterError

WAIT_LOG_PERIOD_S = 5.0
SPIN_PERIOD_S = 0.2
# robot_state_publisher's /robot_description: one latched message.
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _stop_requested():
    """True once run_node's SIGINT/SIGTERM handler (a ``_StopRequest``) has been called."""
    return bool(getattr(signal.getsignal(signal.SIGINT), "requested", False))


def with_robot_description(node, values, timeout_s=0.0):
    """``values`` with ``robot_description`` read from ``robot_description_topic`` when that is
    set and neither ``robot_description`` nor ``robot`` is. ``timeout_s`` > 0: give up after that
    long (``ParameterError`` naming the topic: exit 2). KeyboardInterrupt on a stop request while waiting."""
    topic = values.get("robot_description_topic", "")
    if not topic or values.get("robot_description") or values.get("robot"):
        return values
    import rclpy

    received = []
    subscription = node.create_subscription(String, topic, lambda msg: received.append(msg.data),
                                            ROBOT_DESCRIPTION_QOS)
    resolved = node.resolve_topic_name(topic)
    start = last_log = time.monotonic()
    node.get_logger().info(f"waiting for the URDF on {resolved} (robot_description_topic)")
    try:
        while not received:
            if _stop_requested():
                raise KeyboardInterrupt
            now = time.monotonic()
            if timeout_s and now - start > timeout_s:
                raise ParameterError(f"no URDF arrived on {resolved} (robot_description_topic) within "
                                   f"{timeout_s:g} s: is robot_state_publisher running?")
            if now - last_log >= WAIT_LOG_PERIOD_S:
                node.get_logger().warning(f"still waiting for the URDF on {resolved} ({now - start:.0f} s)")
                last_log = now
            rclpy.spin_once(node, timeout_sec=SPIN_PERIOD_S)
    finally:
        node.destroy_subscription(subscription)
    node.get_logger().info(f"URDF received on {resolved} ({len(received[0])} characters)")
    return {**values, "robot_description": received[0]}
