"""``trajectory`` node: publishes the desired trajectory as ONE latched JointTrajectory.

Builds ``config.trajectory_from(parameters)`` — the same sampled reference the offline run
uses — and publishes it on ``/joint_trajectory`` (transient-local, reliable; a late controller
or arm_sim still gets it) with ``header.stamp = 0``, meaning "anchored at sim time 0" (or, with
``start: now`` for hardware, this node's clock at publication + ``start_delay``), and
``time_from_start`` of point k = k · sample_period. One message covers the whole ``duration``
(10 s at 1 ms is 10,001 points, about 0.5 MB: fine for DDS); after the last point the reference
holds its final position. For longer runs raise ``duration`` or coarsen ``sample_period``.

A parameter change is validated by rebuilding the trajectory (rejected with the reason if it
fails) and then republished; the controller takes it as a new reference and keeps its timing.
``joint_names`` is read-only.
"""

import sys

from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.core import config
from robust_pid_control.nodes import parameters as params
from robust_pid_control.nodes.config_publisher import ConfigPublisher
from robust_pid_control.nodes.conversions import LATCHED_QOS, trajectory_message
from robust_pid_control.nodes.runtime import run_node

NODE_NAME = "trajectory"
READ_ONLY = ("joint_names",)


def _build(values):
    start_delay = config.seconds_or_zero("start_delay", values["start_delay"], "at publication")
    # None: anchored at sim time 0; else the delay from publication
    return config.joint_names(values), config.trajectory_from(values), start_delay if values["start"] == "now" else None


class TrajectoryNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.values = params.declare(self, config.TRAJECTORY, READ_ONLY)
        built = params.build_or_fail(_build, self.values)
        self._publisher = self.create_publisher(JointTrajectory, interface.TRAJECTORY, LATCHED_QOS)
        self._config = ConfigPublisher(self)
        self._publish(built)
        params.ParameterGuard(self, config.TRAJECTORY, self.values, _build,
                              lambda built, _values, _changed: self._publish(built))

    def _publish(self, built):
        names, trajectory, start_delay = built
        stamp_ns = 0 if start_delay is None else self.get_clock().now().nanoseconds + round(start_delay * 1e9)
        self._publisher.publish(trajectory_message(trajectory, names, stamp_ns))
        self._config.publish(self.values)
        self.get_logger().info(f"published {self.values['reference.type']} trajectory on "
                               f"{self._publisher.topic_name}: {trajectory.times_ns.size} points over "
                               f"{trajectory.duration_ns * 1e-9:g} s, starting at {stamp_ns * 1e-9:.3f} s")


HELP = params.help_text(NODE_NAME, "Publishes the desired trajectory (one latched JointTrajectory on "
                        f"{interface.TRAJECTORY_TOPIC}, anchored at sim time 0).", config.TRAJECTORY)


def main(args=None):
    return run_node(NODE_NAME, TrajectoryNode, args=args, help_text=HELP, fast_executor=True)


if __name__ == "__main__":
    sys.exit(main())
