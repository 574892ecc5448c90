"""Node processes: --help, start-up parameter errors, divergence, signals, realtime mode, a stopped arm."""

import math
import re
import signal
import subprocess
import sys

import pytest
from node_helpers import HANG_GUARD_S, NORMAL_PRIORITY, RosSession, node_command, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import stamp_ns

NODES = {name: f"robust_pid_control.nodes.{name}" for name in ("arm_sim", "controller", "trajectory")}
QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def as_tuple(msg):
    return stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity), list(msg.effort)


@pytest.mark.parametrize("node, parameter", [("arm_sim", "rk4_substeps"), ("controller", "lambda1"),
                                             ("trajectory", "sample_period")])
def test_help_lists_the_parameters(node, parameter):
    result = subprocess.run(node_command(NODES[node], args=["--help"]), capture_output=True, text=True, timeout=30)
    assert result.returncode == 0
    assert parameter in result.stdout and "usage:" in result.stdout


@pytest.mark.parametrize("node, parameters, named", [
    ("arm_sim", {"control_period": -1.0}, "control_period"),
    ("arm_sim", {"min_subscribers": -1}, "min_subscribers"),
    ("controller", {"law": "nope"}, "law"),
    ("controller", {"kp": [1.0, -2.0]}, "kp"),
    ("controller", {"kp": "fast"}, "kp"),
    ("controller", {"command_subscriber_nodes": ["arm sim"]}, "command_subscriber_nodes"),
    ("trajectory", {"sample_period": 0.0}, "sample_period"),
])
def test_startup_parameter_error_is_one_line_and_exit_2(ros_domain, node, parameters, named):
    result = subprocess.run(node_command(NODES[node], parameters), capture_output=True, text=True,
                            timeout=HANG_GUARD_S)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and lines[0].startswith(f"{node}: error:"), result.stderr
    assert "Traceback" not in result.stderr


def test_divergence_stops_arm_sim_with_an_error_and_no_nan(ros_domain):
    unstable = {"control_period": 0.002, "effort_limit": [1e9, 1e9]}
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS, as_tuple)
        with start_node(NODES["trajectory"], {"duration": 1.0}), start_node(NODES["controller"], unstable), \
                start_node(NODES["arm_sim"], {**unstable, "min_subscribers": 2, "max_tracking_error": 0.0,
                                              "max_velocity": 0.0, "max_saturated_time": 0.0}) as arm:  # no envelope
            assert arm.wait(timeout=60) == 1, arm.output()
            assert "arm_sim: error: the arm's state diverged" in arm.stderr
            assert "Traceback" not in arm.stderr and "Error occurred at" not in arm.stderr  # no stack trace
            # Error lines only: an INFO line may mention the tracking error (waiting for the reference).
            errors = [line for line in arm.stderr.splitlines() if "[ERROR]" in line or "error:" in line.lower()]
            assert len(errors) == 1, errors
    assert len(states) > 3
    assert all(math.isfinite(v) for state in states for values in state[1:] for v in values)


@pytest.mark.parametrize("signals", [(signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGINT)],
                         ids=["SIGINT", "SIGTERM", "SIGINT-twice"])
def test_signals_stop_every_node_cleanly(ros_domain, signals):
    processes = {name: start_node(module, {"duration": 5.0} if name != "controller" else None)
                 for name, module in NODES.items()}
    try:
        ready = {"arm_sim": "lockstep mode", "controller": "waiting for /joint_trajectory",
                 "trajectory": "published cosine trajectory"}
        for name, process in processes.items():
            process.wait_for_line(ready[name], 30)
        for process in processes.values():
            assert process.stop(signals) == 0, process.output()
            assert "Traceback" not in process.stderr, process.output()
    finally:
        for process in processes.values():
            process.kill()


def test_realtime_mode_steps_on_the_clock_zeroes_torque_without_commands_and_resumes(ros_domain):
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS, as_tuple)
        with start_node(NODES["trajectory"], {"duration": 5.0}), \
                start_node(NODES["controller"], {"control_period": 0.001}) as controller, \
                start_node(NODES["arm_sim"], {"mode": "realtime", "control_period": 0.001, "min_subscribers": 2,
                                              # 1 kHz is unstable for these gains, the unpowered arm falls and a
                                              # loaded machine is slow: without the envelope and the late-step
                                              # rule (test_realtime.py, test_safety_envelope.py) it runs on
                                              "max_tracking_error": 0.0, "max_velocity": 0.0,
                                              "max_saturated_time": 0.0, "realtime.max_late_fraction": 0.0,
                                              **NORMAL_PRIORITY}) as arm:
            arm.wait_for_line("starting at sim time 0", 30)
            # The clock starts with the controller's answer to state 0 (republished until then).
            controller.wait_for_line("reference: ", 30)
            session.wait_until(lambda: len(states) > 300 and any(state[3] != [0.0, 0.0] for state in states),
                               30, "realtime states carrying the controller's torque")
            with session.lock:
                stamps = [state[0] for state in states]
                assert stamps == sorted(stamps) and stamps[0] == 0, stamps[:10]
                running = stamps[stamps.count(0) - 1:]
                assert running == sorted(set(running)), "after state 0: one state per tick, increasing stamps"
            assert controller.stop() == 0
            mark = arm.mark()
            line = arm.wait_for_line(r"no command newer than 0\.01 s on /joint_command: applying zero torque "
                                     r"\(sim time (\d+\.\d+) s\)", 30, mark)
            # A zero-torque step after the controller exited, at sim time t0: a command still in flight
            # may answer a state up to command_timeout before t0; after that, nothing but zero torque.
            # (This process may receive the states well behind arm_sim on a loaded machine: by stamp.)
            quiet_ns = round(float(re.search(r"sim time (\d+\.\d+) s", line).group(1)) * 1e9) + 10_000_000
            session.wait_until(lambda: sum(state[0] > quiet_ns for state in states) > 100, 60,
                               "100 states after the controller stopped")
            with session.lock:
                after = [state for state in states if state[0] > quiet_ns]
                assert all(state[3] == [0.0, 0.0] for state in after), [s for s in after if s[3] != [0.0, 0.0]][:3]
                count = len(states)
            with start_node(NODES["controller"], {"control_period": 0.001}) as restarted:   # resumes
                session.wait_until(lambda: any(state[3] != [0.0, 0.0] for state in states[count:]), 60,
                                   "states carrying the restarted controller's torque")
                assert restarted.stop() == 0
            assert arm.stop() == 0, arm.output()
            assert "late steps" in arm.stderr and "zero-torque steps" in arm.stderr
    assert all(math.isfinite(v) for state in states for values in state[1:] for v in values)


def test_realtime_mode_applies_no_command_that_answers_a_state_older_than_command_timeout(ros_domain):
    """A command that arrives on time but answers a state of long ago (delivered late, e.g. repaired
    after a DDS heartbeat) is no answer: zero torque, as for a controller gone quiet."""
    with RosSession() as session:
        commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)
        states = []

        def answer(msg):  # a controller whose answers are 20 ms stale (command_timeout is 10 ms)
            t = stamp_ns(msg.header.stamp)
            with session.lock:
                states.append(as_tuple(msg))
            command = JointState(name=["joint1", "joint2"], effort=[1.0, 1.0])
            command.header.stamp.nanosec = max(0, t - 20_000_000)
            commands.publish(command)

        session.node.create_subscription(JointState, interface.JOINT_STATES_TOPIC, answer, QOS)
        with start_node(NODES["arm_sim"], {"mode": "realtime", "control_period": 0.001, "duration": 0.3,
                                          "disturbance.type": "none", "command_timeout": 0.01,
                                          "max_tracking_error": 0.0, "max_velocity": 0.0,
                                          "max_saturated_time": 0.0, "realtime.max_late_fraction": 0.0}) as arm:
            assert arm.wait(timeout=120) == 0, arm.output()
        session.wait_until(lambda: any(state[0] == 300_000_000 for state in states), 60, "the last state")
        with session.lock:
            # The answer to state 0 (stamp 0) is fresh until 10 ms; every later one is 20 ms old.
            late = [state for state in states if state[0] > 11_000_000]
        assert len(late) > 250 and all(state[3] == [0.0, 0.0] for state in late), \
            [state for state in late if state[3] != [0.0, 0.0]][:3]


def test_controller_says_when_the_states_stop_and_when_they_come_back(ros_domain):
    """arm_sim killed: the controller has nothing to answer; it says so once, and keeps running."""
    with RosSession() as session:
        commands = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, QOS, as_tuple)
        states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, QOS)
        with start_node(NODES["trajectory"], {"duration": 2.0}), start_node(NODES["controller"]) as controller:
            controller.wait_for_line(r"reference: 2001 points", 30)
            session.wait_until(lambda: states.get_subscription_count() > 0, 10, "the controller's subscription")
            for k in range(3):
                state = JointState(name=["joint1", "joint2"], position=[0.6, 0.3], velocity=[0.0, 0.0])
                state.header.stamp.nanosec = k * 500_000

                def answered(k=k, state=state):
                    # Until its publisher has discovered our subscription the controller drops states
                    # (min_command_subscribers): republish until answered (a repeat gets the cached answer).
                    states.publish(state)
                    return any(c[0] == k * 500_000 for c in commands)

                session.wait_until(answered, 10, f"the answer to {k}")
            controller.wait_for_line(r"no new state on /joint_states for 2 s after sim time 0\.0010 s "
                                     r"\(arm_sim stopped\?\)", 30)
            mark = controller.mark()
            state.header.stamp.nanosec = 3 * 500_000
            states.publish(state)
            again = controller.wait_for_line(r"states again on /joint_states \(sim time 0\.0015 s\)", 30, mark)
            assert controller.running()
            with controller._changed:
                lines = list(controller.lines["stderr"])
            silent_period = lines[:lines.index(again)]
            assert sum("no new state on" in line for line in silent_period) == 1, "said once, not every 0.5 s"


def test_help_does_not_need_ros():
    result = subprocess.run([sys.executable, "-c", "import sys; from robust_pid_control.nodes.arm_sim import main; "
                             "sys.exit(main(['arm_sim', '--help']))"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and "min_subscribers" in result.stdout
