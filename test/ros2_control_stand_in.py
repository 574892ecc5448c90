"""A ros2_control stand-in for the tests: joint_state_broadcaster + JointGroupEffortController
around the paper's plant (core's ArmPlant), stepping in sim time.

    python test/ros2_control_stand_in.py --law LAW --duration S --output run.npz [--ros-args ...]

What a controller_manager does at update k — read the hardware (the state x_k), the broadcaster
publishes it on /joint_states (position, velocity, and effort = the torque the hardware applied
over the last period), the JointGroupEffortController writes the last Float64MultiArray it received
on /effort_controller/commands — happens here when the command that update writes is there: the
answer to state k − 1. So the plant applies each answer one update late, as the real one does,
and the loop's result does not depend on how fast this machine is (the pace is the controller's).
The plant and its parameters are the offline run's (``core.offline.build_loop`` with the
controller's ``command_type: float64_multi_array``): the same loop ``simulate`` runs with one
period of command delay.

State 0 is republished every 0.1 s until the first command arrives (the controller answers only
once it has a reference and a subscriber); it answers every copy with its cached command, so
copies of the first command are skipped by content (Float64MultiArray has no stamp). Ends after
``--duration`` of sim time, writing t_ns, q, qd (states 0..N−1), tau (applied over [t_k, t_k+1))
and the final state to ``--output``; exit 0.
"""

import argparse
import sys

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from robust_pid_control import interface
from robust_pid_control.core.offline import build_loop, experiment_parameters
from robust_pid_control.nodes.conversions import LOOP_PUBLISHER_QOS, LOOP_SUBSCRIPTION_QOS

EFFORT_COMMANDS = "/effort_controller/commands"
REPUBLISH_S = 0.1


def stand_in_parameters(law, duration_s):
    """{node: parameters} of the loop the stand-in closes (the controller's float64_multi_array)."""
    parameters = experiment_parameters(law=law, duration_s=duration_s)
    parameters["controller"]["command_type"] = "float64_multi_array"
    return parameters


class Ros2ControlStandIn:
    def __init__(self, node, law, duration_s):
        self.plant, _, arm = build_loop(stand_in_parameters(law, duration_s), warn=False)
        assert self.plant.command_delay_periods == 1
        self.node, self.period_ns, self.joint_names = node, arm.period_ns, list(arm.joint_names)
        self.steps = round(duration_s * 1e9 / self.period_ns)
        self.q, self.qd = np.array(arm.initial_position, dtype=float), np.array(arm.initial_velocity, dtype=float)
        self.k = 0                                   # the state published last
        self.written = np.zeros(len(self.joint_names))   # the command written at the last update
        self.first = None                            # the first command, to skip its copies
        self.log = {"t_ns": [], "q": [], "qd": [], "tau": []}
        self.done = False
        self.states = node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, LOOP_PUBLISHER_QOS)
        node.create_subscription(Float64MultiArray, EFFORT_COMMANDS, self.on_command, LOOP_SUBSCRIPTION_QOS)
        self.timer = node.create_timer(REPUBLISH_S, self.publish_state)
        self.applied = np.zeros(len(self.joint_names))   # over the last period: the state's effort
        self.publish_state()

    def publish_state(self):
        msg = JointState(name=self.joint_names, position=self.q.tolist(), velocity=self.qd.tolist(),
                         effort=self.applied.tolist())
        msg.header.frame_id = "base_link"
        t_ns = self.k * self.period_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        self.states.publish(msg)

    def on_command(self, msg):
        command = np.array(msg.data, dtype=float)
        if self.done:
            return
        if self.first is None:
            self.first = command
            self.timer.cancel()
        elif self.k == 1 and np.array_equal(command, self.first):
            return          # a copy of the answer to a republished state 0
        self.update(command)

    def update(self, command):
        """Update k + 1: the hardware integrated [t_k, t_k+1) with the command written at update
        k; read, broadcast, write the answer to state k (``command``)."""
        t_ns = self.k * self.period_ns
        tau = self.plant.applied_torque(self.written)
        for name, value in (("t_ns", t_ns), ("q", self.q), ("qd", self.qd), ("tau", tau)):
            self.log[name].append(value)
        self.q, self.qd = self.plant.step(t_ns, self.period_ns, self.q, self.qd, tau)
        self.applied, self.written = tau, command
        self.k += 1
        self.publish_state()
        self.done = self.k >= self.steps


def main():
    argv = rclpy.utilities.remove_ros_args(sys.argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", required=True)
    parser.add_argument("--duration", type=float, required=True)
    parser.add_argument("--output", required=True)
    options = parser.parse_args(argv[1:])
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("ros2_control_stand_in")
    stand_in = Ros2ControlStandIn(node, options.law, options.duration)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not stand_in.done:
        executor.spin_once(timeout_sec=0.1)
    np.savez(options.output, **{name: np.array(values) for name, values in stand_in.log.items()},
             final_q=stand_in.q, final_qd=stand_in.qd)
    print(f"ros2_control stand-in: {stand_in.k} updates, sim time {stand_in.k * stand_in.period_ns * 1e-9:g} s",
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
