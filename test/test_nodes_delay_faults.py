"""Faults of the delayed loop (issue 20), with real node processes:

* a controller restarted mid-run (lockstep, D = 2) resumes the pipeline: its commands in flight
  start from the effort /joint_states reports as applied, arm_sim holds that torque over the ticks
  whose answers died with the old controller, and the new controller's commands are exactly those of
  a fresh offline compensator started so;
* the controller killed in real time with D = 2: the commands already queued are applied, then the
  last one is held until ``command_timeout`` and the torque is zero; the envelope ends the run.

Speed-independent: the restart is cut where the test says (the commands pass through this
process), and every wait is for an event, with the hang guard.
"""

import numpy as np
from node_helpers import (
    ARM_SIM,
    CONTROLLER,
    HANG_GUARD_S,
    PERIOD_NS,
    TRAJECTORY,
    NodeProcess,
    RosSession,
    collect_qos,
    first_per_stamp,
    kill_controller_in_real_time,
    node_command,
    start_node,
    state_tuple,
)
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.core import config
from robust_pid_control.core.delay import DelayCompensator
from robust_pid_control.core.simulation import ControllerStep
from robust_pid_control.nodes.conversions import stamp_ns

COLLECT_QOS = collect_qos()
FIRST_TOPIC, SECOND_TOPIC = "/test/first_controller_command", "/test/second_controller_command"
DELAY = 2
LAW = "adaptive_pd_known"


def controller_on(topic, parameters):
    """The controller node publishing its commands on ``topic`` (this test forwards them)."""
    command = [*node_command(CONTROLLER, parameters), "-r", f"{interface.JOINT_COMMAND_TOPIC}:={topic}"]
    return NodeProcess(command, name="controller")


def command_tuple(msg):
    return stamp_ns(msg.header.stamp), list(msg.effort)


def test_a_controller_restarted_mid_run_resumes_the_pipeline_from_the_applied_torque(ros_domain):
    duration_s, cut_tick = 1.0, 600          # the first controller's commands reach arm_sim up to this tick
    steps = round(duration_s * 1e9 / PERIOD_NS)
    parameters = {"law": LAW, "command_delay_periods": DELAY}
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, COLLECT_QOS, state_tuple)
        second = []
        publisher = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, COLLECT_QOS)

        def forward_first(msg):         # the first controller "dies" after the command for cut_tick
            if stamp_ns(msg.header.stamp) <= cut_tick * PERIOD_NS:
                publisher.publish(msg)

        def forward_second(msg):
            with session.lock:
                second.append(command_tuple(msg))
            publisher.publish(msg)

        session.node.create_subscription(JointState, FIRST_TOPIC, forward_first, COLLECT_QOS)
        session.node.create_subscription(JointState, SECOND_TOPIC, forward_second, COLLECT_QOS)
        waiting_tick = cut_tick + 1
        with start_node(TRAJECTORY, {"duration": duration_s}) as trajectory, \
                controller_on(FIRST_TOPIC, parameters) as first, \
                start_node(ARM_SIM, {"duration": duration_s, "command_delay_periods": DELAY,
                                     "min_subscribers": 2}) as arm:
            # arm_sim steps through cut_tick and then waits at the next tick, republishing its state.
            arm.wait_for_line(r"waiting for controller on /joint_command \(sim time 0\.3005 s\)", HANG_GUARD_S)
            first.kill()
            with controller_on(SECOND_TOPIC, parameters) as restarted:
                # On a failure, the restarted controller's and the trajectory's own lines too.
                try:
                    status = arm.wait(timeout=HANG_GUARD_S)
                except AssertionError as hang:
                    raise AssertionError(f"{hang}\n{restarted.output()}{trajectory.output()}") from None
                assert status == 0, arm.output() + restarted.output() + trajectory.output()
                joined = arm.wait_for_line(r"controller joined the loop at sim time", 10)
                assert "at sim time 0.3005 s: its first command is for 0.3015 s; the 2 ticks before hold" in joined
                took = restarted.wait_for_line(r"first state at sim time", 10)
                assert "first state at sim time 0.3005 s: the 2 commands in flight are taken as the applied" in took
                session.wait_until(lambda: any(s[0] == steps * PERIOD_NS for s in states), 10, "the last state")
                session.wait_until(lambda: any(c[0] == (steps - 1 + DELAY) * PERIOD_NS for c in second), 10,
                                   "the new controller's answer to the state before the last")
                assert restarted.stop() == 0 and trajectory.stop() == 0, restarted.output() + trajectory.output()
    received = first_per_stamp(states)
    assert [s[0] for s in received] == [k * PERIOD_NS for k in range(steps + 1)]
    held = received[waiting_tick][3]
    assert any(held) and str(held) in took
    # The ticks whose answers were lost hold the torque applied when the new controller joined ...
    for k in range(waiting_tick + 1, waiting_tick + DELAY + 1):
        assert received[k][3] == held, f"state {k}: effort {received[k][3]}, not the held {held}"
    # ... and the new controller is a fresh compensator whose commands in flight were that torque:
    # offline, fed the same states from the one it joined at, it computes the same commands, bit for bit.
    values = config.defaults(config.CONTROLLER) | parameters
    trajectory_parameters = config.defaults(config.TRAJECTORY) | {"duration": duration_s}
    fresh = DelayCompensator(ControllerStep(config.law_from(values), config.trajectory_from(trajectory_parameters),
                                            values["effort_limit"], PERIOD_NS), DELAY, "predict", PERIOD_NS)
    fresh.observe_applied(held)
    sent = dict(first_per_stamp(second))
    assert min(sent) == (waiting_tick + DELAY) * PERIOD_NS
    for k in range(waiting_tick, steps):
        t_ns, q, qd, _ = received[k]
        np.testing.assert_array_equal(sent[t_ns + DELAY * PERIOD_NS], fresh.command(t_ns, q, qd),
                                      err_msg=f"the answer to state {k}")
    # And arm_sim applied them: the effort of state k + 1 is the command for tick k.
    for k in range(waiting_tick + DELAY, steps):
        assert received[k + 1][3] == sent[k * PERIOD_NS], f"tick {k}"


# As test_faults.py: a gentle PD + gravity keeps the arm within the initial error on a loaded
# machine; unpowered, it falls past 1 rad within about a second.
GENTLE = {"law": "pd_gravity", "kp": [100.0, 40.0], "kd": [10.0, 8.0], "command_delay_periods": DELAY}


def test_the_controller_killed_in_real_time_with_delay_means_zero_torque_after_command_timeout(ros_domain):
    arm = kill_controller_in_real_time(GENTLE, {"command_delay_periods": DELAY, "max_tracking_error": 1.0,
                                                "realtime.max_late_fraction": 0.0}, COLLECT_QOS)
    errors = [line for line in arm.stderr.splitlines() if line.startswith("arm_sim: error:")]
    assert len(errors) == 1 and "safety envelope broken" in errors[0] and "max_tracking_error = 1 rad" in errors[0], \
        arm.output()
    assert "command delay 2 periods" in arm.stderr and "Traceback" not in arm.stderr
