"""arm_sim + trajectory + controller as real processes: the lockstep loop equals the offline run
bit for bit, and the law switches at run time through the parameter service."""

import math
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
    start_relayed_controller,
    state_tuple,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from robust_pid_control import interface
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.nodes.conversions import LATCHED_SUBSCRIPTION_QOS, stamp_ns

COLLECT_QOS = collect_qos()


# Every law family: the 2-joint scalar form (adaptive laws) and the array form (references).
@pytest.mark.parametrize("law", ["robust_adaptive_pid_known", "adaptive_pd_known", "pd_gravity", "computed_torque"])
def test_lockstep_run_reproduces_the_offline_run(ros_domain, law):
    duration = 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(experiment_parameters(law=law, duration_s=duration))
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, COLLECT_QOS, state_tuple)
        with start_node(TRAJECTORY, {"duration": duration}) as trajectory, \
                start_node(CONTROLLER, {"law": law}) as controller, \
                start_node(ARM_SIM, {"duration": duration, "min_subscribers": 2}) as arm:
            status = arm.wait(timeout=90)
            assert status == 0, arm.output()
            assert "finished: sim time 2.000 s" in arm.stderr
            session.wait_until(lambda: any(s[0] == 4000 * PERIOD_NS for s in states), 10, "the last state")
            assert trajectory.stop() == 0 and controller.stop() == 0, trajectory.output() + controller.output()
    received = first_per_stamp(states)
    assert [s[0] for s in received] == [k * PERIOD_NS for k in range(4001)]
    q = np.array([s[1] for s in received])
    qd = np.array([s[2] for s in received])
    effort = np.array([s[3] for s in received])
    expected_q = np.vstack([log.q, log.final_q])
    expected_qd = np.vstack([log.qd, log.final_qd])
    max_dq = np.max(np.abs(q - expected_q))
    print(f"{law}: max |dq| = {max_dq:.3g} rad, max |dqd| = {np.max(np.abs(qd - expected_qd)):.3g} rad/s")
    assert max_dq <= 1e-9
    assert np.max(np.abs(qd - expected_qd)) <= 1e-9
    # effort of state k = torque applied over [t_{k-1}, t_k]; zero for k = 0
    assert np.array_equal(effort[0], [0.0, 0.0])
    assert np.max(np.abs(effort[1:] - log.tau)) <= 1e-9


def internals_tuple(msg):
    return msg.header.frame_id, stamp_ns(msg.header.stamp), list(msg.name), list(msg.position)


def test_law_switch_and_rejected_changes_while_running(ros_domain):
    with RosSession() as session:
        internals = session.collect(JointState, interface.INTERNALS_TOPIC, COLLECT_QOS, internals_tuple)
        configs = session.collect(String, interface.CONFIG_TOPIC, LATCHED_SUBSCRIPTION_QOS, lambda m: m.data)
        session.relay_commands(COLLECT_QOS)  # the loop runs at this process's pace: no internals lost
        with start_node(TRAJECTORY, {"duration": 30.0}), start_relayed_controller() as controller, \
                start_node(ARM_SIM) as arm:
            try:
                session.wait_until(lambda: len(internals) > 100, 60, "internals")
            except AssertionError as error:
                raise AssertionError(f"{error}\n{arm.output()}\n{controller.output()}") from None
            assert internals[-1][0] == "robust_adaptive_pid_known"

            results = session.set_parameters("controller", {"law": "adaptive_pd_known"})
            assert results[0].successful, results[0].reason
            session.wait_until(lambda: internals[-1][0] == "adaptive_pd_known", 10, "the switch")
            labels = internals[-1][2]
            assert "ie/joint1" in labels and "p_hat/p1" in labels

            rejected = {
                "law": ({"law": "nope"}, "unknown law"),
                "kp": ({"kp": [-1.0, 400.0]}, "kp"),
                "ki != kd": ({"law": "robust_adaptive_pid_known", "ki": [100.0, 150.0]}, "condition (28)"),
                "read-only": ({"control_period": 0.001}, "read-only"),
                "type": ({"internals_decimation": "two"}, "internals_decimation"),
            }
            for case, (values, reason) in rejected.items():
                before = internals[-1][1]
                results = session.set_parameters("controller", values, atomically=True)
                assert not results[0].successful, case
                assert reason in results[0].reason, (case, results[0].reason)
                session.wait_until(lambda before=before: internals[-1][1] > before + 50 * PERIOD_NS, 10,
                                   f"the loop to keep running after the rejected {case}")
                assert internals[-1][0] == "adaptive_pd_known", case

            results = session.set_parameters("controller", {"kp": [800.0, 300.0]})
            assert results[0].successful, results[0].reason
            session.wait_until(lambda: any('"kp": [800.0, 300.0]' in c for c in configs), 10, "the new config")
            assert arm.running() and controller.running()
    values = [v for record in internals for v in record[3]]
    assert all(math.isfinite(v) for v in values)
