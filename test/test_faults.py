"""Faults of the running loop (issue 11), each with real node processes killed by SIGKILL:

* the controller killed in real time: arm_sim applies zero torque after ``command_timeout``,
  warns, and the safety envelope stops the run (exit 1, one line);
* arm_sim killed: the controller says the states stopped, and it still stops cleanly;
* the recorder killed: the loop runs to its end unaffected; the bag reads back to its last chunk.

No verdict depends on the machine's speed: every wait is for an event, with the hang guard.
"""

import time

from node_helpers import RosSession, kill_controller_in_real_time, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.bag.recovery import recover_messages
from robust_pid_control.nodes.conversions import stamp_ns

NODES = {name: f"robust_pid_control.nodes.{name}" for name in ("arm_sim", "controller", "trajectory", "recorder")}
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# A gentle PD + gravity compensation: it tracks within the initial error (0.7 rad) even when its
# answers come several periods late (offline: the same at 200 Hz), so on a loaded machine the arm
# is under control until the controller dies. Unpowered, the arm falls: |e| passes 1 rad within
# about a second (offline, zero torque from the start: 2.1 rad after 1.6 s).
GENTLE = {"law": "pd_gravity", "kp": [100.0, 40.0], "kd": [10.0, 8.0]}
MAX_TRACKING_ERROR = 1.0


def test_controller_killed_in_real_time_means_zero_torque_a_warning_and_the_envelope_stop(ros_domain):
    # a slow machine must not end the run before the fault: no late-step rule
    arm = kill_controller_in_real_time(GENTLE, {"max_tracking_error": MAX_TRACKING_ERROR,
                                                "realtime.max_late_fraction": 0.0}, QOS)
    errors = [line for line in arm.stderr.splitlines() if line.startswith("arm_sim: error:")]
    assert len(errors) == 1 and errors[0].startswith("arm_sim: error: safety envelope broken at sim time"), arm.output()
    assert f"> max_tracking_error = {MAX_TRACKING_ERROR:g} rad" in errors[0]
    assert "Traceback" not in arm.stderr


def test_arm_sim_killed_the_controller_says_so_and_still_stops_cleanly(ros_domain):
    with RosSession() as session:
        stamps = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS, lambda msg: stamp_ns(msg.header.stamp))
        with start_node(NODES["trajectory"], {"duration": 60.0}) as trajectory, \
                start_node(NODES["controller"]) as controller, start_node(NODES["arm_sim"]) as arm:
            session.wait_until(lambda: any(stamp > 0 for stamp in list(stamps)), 60, "the loop stepping")
            arm.kill()
            controller.wait_for_line(r"no new state on /joint_states for 2 s after sim time .* \(arm_sim stopped\?\)",
                                     60)
            assert controller.running()
            assert controller.stop() == 0, controller.output()
            assert trajectory.stop() == 0, trajectory.output()
    assert "Traceback" not in controller.stderr


def test_recorder_killed_the_loop_runs_on_and_the_bag_reads_to_its_last_chunk(ros_domain, tmp_path):
    duration_s, chunk_size = 3.0, 16384
    mcap = tmp_path / "bag" / "bag_0.mcap"
    recorder = start_node(NODES["recorder"], {"output_directory": str(tmp_path), "bag_name": "bag",
                                              "chunk_size": chunk_size, "log_time": "stamp"})
    with recorder, start_node(NODES["trajectory"], {"duration": duration_s}) as trajectory, \
            start_node(NODES["controller"], {"min_command_subscribers": 2}) as controller:
        recorder.wait_for_line("recording 6 topics", 60)
        with start_node(NODES["arm_sim"], {"duration": duration_s, "min_subscribers": 2}) as arm:
            deadline = time.monotonic() + 120       # the hang guard: a few complete chunks on disk
            while len(recover_messages(mcap).messages) < 100:
                assert time.monotonic() < deadline and arm.running(), arm.output()
                time.sleep(0.05)
            recorder.kill()
            assert arm.wait(timeout=300) == 0, arm.output()
            assert f"finished: sim time {duration_s:.3f} s" in arm.stderr, arm.output()
        assert controller.stop() == 0 and trajectory.stop() == 0
    recovered = recover_messages(mcap)
    assert not recovered.closed and "was not closed" in recovered.problem
    # (A state republished while arm_sim waited for its answer is there twice.)
    states = sorted({m.publish_time_ns for m in recovered.messages if m.topic == interface.JOINT_STATES_TOPIC})
    # Every complete chunk is there: the states from t = 0 without a gap, as far as they go.
    assert states and states == [k * 500_000 for k in range(len(states))]
    assert states[-1] < duration_s * 1e9, "the recorder died before the end of the run"
