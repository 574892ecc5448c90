"""How the controller learns the real-time command delay (issue 20): a real-time arm_sim announces
the D it applies on ``joint_command/delay_periods`` (std_msgs/UInt32, reliable + transient local,
relative to the namespace), and the controller sets its own ``command_delay_periods`` to it — so
``ros2 param get`` and the bag's config show it — and stamps its answers for tick t + D·T.
Here this test is arm_sim: it announces, publishes a state and reads the answer's stamp."""

import os

import pytest
from node_helpers import CONTROLLER, HANG_GUARD_S, TRAJECTORY, RosSession, collect_qos, start_node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32

from robust_pid_control import interface
from robust_pid_control.nodes import realtime
from robust_pid_control.nodes.conversions import set_stamp, stamp_ns
from robust_pid_control.nodes.realtime import COMMAND_DELAY_TOPIC, apply_os_settings

PERIOD_NS = 500_000
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_the_controller_follows_the_announced_command_delay(ros_domain):
    with RosSession() as session:
        answers = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, collect_qos(),
                                  lambda msg: stamp_ns(msg.header.stamp))
        states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, collect_qos())
        announcement = session.node.create_publisher(UInt32, "/" + COMMAND_DELAY_TOPIC, LATCHED)
        announcement.publish(UInt32(data=3))

        def publish_state(t_ns):
            msg = JointState(name=["joint1", "joint2"], position=[0.6, 0.3], velocity=[0.0, 0.0], effort=[0.0, 0.0])
            set_stamp(msg.header.stamp, t_ns)
            states.publish(msg)

        with start_node(TRAJECTORY, {"duration": 2.0}), start_node(CONTROLLER) as controller:
            line = controller.wait_for_line(r"arm_sim applies each command 3 periods after its state", HANG_GUARD_S)
            assert "(/joint_command/delay_periods): command_delay_periods 0 → 3" in line
            controller.wait_for_line("reference: ", HANG_GUARD_S)

            def answered(t_ns):
                def check():
                    publish_state(t_ns)     # republished until answered (the controller may not match yet)
                    return t_ns + 3 * PERIOD_NS in answers
                return check

            session.wait_until(answered(0), HANG_GUARD_S, "the answer to state 0, stamped for tick 3",
                               lambda: f"answers stamped {sorted(set(answers))[:5]}")
            session.wait_until(answered(PERIOD_NS), HANG_GUARD_S, "the answer to state 1, stamped for tick 4")
            assert controller.running()
            assert controller.stop() == 0, controller.output()
    assert "Traceback" not in controller.stderr


@pytest.mark.parametrize("whole_process", [False, True])
def test_a_refused_priority_says_what_to_set(monkeypatch, whole_process):
    def refuse(*_args):
        raise PermissionError(1, os.strerror(1))

    monkeypatch.setattr(realtime.os, "sched_setscheduler", refuse)
    warnings = []
    assert apply_os_settings(50, False, warnings.append, whole_process=whole_process) is False
    assert len(warnings) == 1, warnings
    for said in ("realtime.priority = 50: SCHED_FIFO refused by the OS (Operation not permitted)",
                 "rtprio 99' in /etc/security/limits.conf", "CAP_SYS_NICE", "realtime.priority: 0 turns"):
        assert said in warnings[0], warnings[0]
    assert apply_os_settings(0, False, warnings.append) is False and len(warnings) == 1   # 0: not even asked
