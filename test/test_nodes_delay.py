"""Command delay on real processes (issue 20): arm_sim applies the answer to state k at tick
k + D, the controller stamps it so and predicts over the commands in flight; the pipelined
lockstep loop equals ``simulate --command-delay D`` bit for bit."""

import warnings

import numpy as np
import pytest
from node_helpers import (
    ARM_SIM,
    CONTROLLER,
    PERIOD_NS,
    TRAJECTORY,
    RosSession,
    collect_qos,
    first_per_stamp,
    start_node,
    state_tuple,
)
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.nodes.conversions import stamp_ns

COLLECT_QOS = collect_qos()


def command_tuple(msg):
    return stamp_ns(msg.header.stamp), list(msg.effort)


def seen(commands, controller):
    ticks = sorted(c[0] // PERIOD_NS for c in commands)
    return f"last command ticks seen: {ticks[-8:]} of {len(ticks)}; {controller.output()[-2000:]}"


@pytest.mark.parametrize("law", ["robust_adaptive_pid_unknown", "adaptive_pd_known"])
def test_the_pipelined_lockstep_loop_with_two_periods_of_delay_is_the_offline_run(ros_domain, law):
    duration, delay = 1.0, 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(experiment_parameters(law=law, duration_s=duration, command_delay=delay))
    steps = round(duration * 1e9 / PERIOD_NS)
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, COLLECT_QOS, state_tuple)
        commands = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, COLLECT_QOS, command_tuple)
        with start_node(TRAJECTORY, {"duration": duration}) as trajectory, \
                start_node(CONTROLLER, {"law": law, "command_delay_periods": delay,
                                        # arm_sim and this session: answering while only arm_sim listened, a
                                        # loaded suite's run ended before the session's subscription matched
                                        # (0 commands seen of the whole run)
                                        "min_command_subscribers": 2}) as controller, \
                start_node(ARM_SIM, {"duration": duration, "min_subscribers": 2,
                                     "command_delay_periods": delay}) as arm:
            assert arm.wait(timeout=90) == 0, arm.output()
            assert f"command delay {delay} periods (0 commands dropped" in arm.stderr
            session.wait_until(lambda: any(s[0] == steps * PERIOD_NS for s in states), 10, "the last state")
            session.wait_until(lambda: any(c[0] == (steps - 1) * PERIOD_NS for c in commands), 10,
                               "the command arm_sim applied last", lambda: seen(commands, controller))
            assert trajectory.stop() == 0 and controller.stop() == 0, trajectory.output() + controller.output()
    received = first_per_stamp(states)
    assert [s[0] for s in received] == [k * PERIOD_NS for k in range(steps + 1)]
    np.testing.assert_array_equal(np.array([s[1] for s in received]), np.vstack([log.q, log.final_q]))
    np.testing.assert_array_equal(np.array([s[2] for s in received]), np.vstack([log.qd, log.final_qd]))
    # effort of state k: the torque applied over [t_{k-1}, t_k] (zero for k = 0 and the first D ticks)
    effort = np.array([s[3] for s in received])
    np.testing.assert_array_equal(effort[1:], log.tau)
    np.testing.assert_array_equal(log.tau[:delay], np.zeros((delay, 2)))
    # Each command is stamped with the tick it acts at: the answer to state k with t_{k+D}.
    sent = {c[0]: c[1] for c in first_per_stamp(commands)}
    assert min(sent) == delay * PERIOD_NS
    for k in range(delay, steps):
        np.testing.assert_array_equal(sent[k * PERIOD_NS], log.tau[k])
