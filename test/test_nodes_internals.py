"""The running controller's internals: decimation, what a run-time law switch carries over, and
the sampling warning. The test plays the arm: it publishes state k once command k - 1 arrived."""

import math

import pytest
from node_helpers import RosSession, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import set_stamp, stamp_ns

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 500_000
NAMES = ["joint1", "joint2"]
Q = [0.6, 0.3]          # held still: the error to the cosine reference stays ~0.4 rad, 0.7 rad


class PlayedArm:
    """Publishes states to a running controller and collects its commands and internals."""

    def __init__(self, session):
        self.session = session
        self.commands = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, QOS,
                                        lambda msg: (stamp_ns(msg.header.stamp), list(msg.effort)))
        self.internals = session.collect(JointState, interface.INTERNALS_TOPIC, QOS, lambda msg: (
            stamp_ns(msg.header.stamp), msg.header.frame_id, dict(zip(msg.name, msg.position, strict=True))))
        self.states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, QOS)
        self.step = 0

    def play(self, steps):
        """Publish the next ``steps`` states, each after the command for the previous one."""
        for _ in range(steps):
            msg = JointState(name=NAMES, position=Q, velocity=[0.0, 0.0])
            set_stamp(msg.header.stamp, self.step * PERIOD_NS)
            t_ns = self.step * PERIOD_NS
            self.states.publish(msg)
            self.session.wait_until(lambda t_ns=t_ns: any(c[0] == t_ns for c in self.commands), 30,
                                    f"the command for {t_ns} ns")
            self.step += 1

    def internals_at(self, step):
        """The internals of ``step`` (waits for them: they follow the command)."""
        t_ns = step * PERIOD_NS
        self.session.wait_until(lambda: any(i[0] == t_ns for i in self.internals), 30, f"internals of {t_ns} ns")
        with self.session.lock:
            return next(i for i in self.internals if i[0] == t_ns)


def started_controller(session, parameters):
    controller = start_node("robust_pid_control.nodes.controller", parameters)
    controller.wait_for_line("reference: ", 60)
    session.wait_until(lambda: session.node.count_subscribers(interface.JOINT_STATES_TOPIC) > 0, 30,
                       "the controller's state subscription")
    return controller


def test_internals_are_published_every_decimation_th_step(ros_domain):
    with RosSession() as session, start_node("robust_pid_control.nodes.trajectory", {"duration": 2.0}):
        arm = PlayedArm(session)
        with started_controller(session, {"internals_decimation": 3}) as controller:
            arm.play(8)
            arm.internals_at(6)
            # One writer delivers in order; the next decimated step (9) proves nothing more came.
            arm.play(2)
            arm.internals_at(9)
            with session.lock:
                stamps = [i[0] for i in arm.internals]
            assert controller.running()
    assert stamps == [0, 3 * PERIOD_NS, 6 * PERIOD_NS, 9 * PERIOD_NS]


def test_a_law_switch_keeps_p_hat_and_restarts_the_integral_b_hat_and_epsilon(ros_domain):
    with RosSession() as session, start_node("robust_pid_control.nodes.trajectory", {"duration": 2.0}):
        arm = PlayedArm(session)
        with started_controller(session, {"law": "robust_adaptive_pid_unknown"}) as controller:
            arm.play(200)
            before, last_old = arm.internals_at(198)[2], arm.internals_at(199)[2]
            assert last_old["b_hat"] > 0.0 and last_old["epsilon"] != 1.0 and abs(last_old["ie/joint1"]) > 1e-3

            [result] = session.set_parameters("controller", {"law": "robust_adaptive_pid_known"})
            assert result.successful, result.reason
            arm.play(1)
            _t, law, first_new = arm.internals_at(200)
            assert law == "robust_adaptive_pid_known"
            # ∫e restarts: the snapshot is taken before the first update advances it.
            assert first_new["ie/joint1"] == 0.0 and first_new["ie/joint2"] == 0.0
            # P̂ carries over: it continues from the old law's (one adaptation step on), far from P̂(0) = 0.
            for label in ("p_hat/p1", "p_hat/p2", "p_hat/p3"):
                step = abs(last_old[label] - before[label])
                assert abs(first_new[label] - last_old[label]) <= 3 * step + 1e-12, label
                assert abs(first_new[label]) > 100 * step, f"{label} restarted instead of carried over"

            [result] = session.set_parameters("controller", {"law": "robust_adaptive_pid_unknown"})
            assert result.successful, result.reason
            arm.play(1)
            _t, law, back = arm.internals_at(201)
            assert law == "robust_adaptive_pid_unknown"
            # b̂ and ε restart at b̂(0) = 0 and ε(0) = 1 (config defaults), ∫e at 0.
            assert back["b_hat"] == 0.0 and back["epsilon"] == 1.0 and back["ie/joint1"] == 0.0
            assert controller.running()
    values = [v for record in arm.internals for v in record[2].values()]
    assert all(math.isfinite(v) for v in values)


@pytest.mark.parametrize("period, warned", [(0.001, True), (0.0005, False)], ids=["1kHz", "2kHz"])
def test_controller_warns_when_the_rate_is_too_low_for_the_gains(ros_domain, period, warned):
    # The paper's gains need >= 1.5 kHz (NOTES.md, "Sampling matters"): 1 kHz warns, 2 kHz does not.
    with start_node("robust_pid_control.nodes.controller", {"control_period": period}) as controller:
        controller.wait_for_line("waiting for /joint_trajectory", 60)
        assert controller.stop() == 0, controller.output()
    warning = [line for line in controller.stderr.splitlines() if "control rate" in line and "too low" in line]
    if warned:
        assert len(warning) == 1 and "control rate 1000 Hz is too low" in warning[0], controller.stderr
        assert "WARN" in warning[0]
    else:
        assert warning == [], controller.stderr
