"""The controller driving ros2_control (issue 20 item 5): ``command_type: float64_multi_array``
with the paper's gains, against a stand-in for joint_state_broadcaster + JointGroupEffortController
(test/ros2_control_stand_in.py: the paper's plant, each command applied one update late).

The controller counts the forward controller's period and predicts over it, so the arm tracks as
the undelayed loop does; the stand-in steps when the command of an update is there, so the
verdict does not depend on the machine's speed.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from node_helpers import CONTROLLER, HANG_GUARD_S, TRAJECTORY, NodeProcess, start_node
from ros2_control_stand_in import stand_in_parameters

from robust_pid_control.core.metrics import tracking_metrics
from robust_pid_control.core.offline import experiment_parameters, run_offline

STAND_IN = Path(__file__).with_name("ros2_control_stand_in.py")
DURATION_S = 2.0


@pytest.mark.parametrize("law", ["robust_adaptive_pid_known"])
def test_the_paper_gains_track_a_ros2_control_loop_one_update_late(ros_domain, tmp_path, law):
    output = tmp_path / "stand_in.npz"
    with start_node(TRAJECTORY, {"duration": DURATION_S}) as trajectory, \
            start_node(CONTROLLER, {"law": law, "command_type": "float64_multi_array",
                                    "state_timeout": 0.0}) as controller, \
            NodeProcess([sys.executable, str(STAND_IN), "--law", law, "--duration", str(DURATION_S),
                         "--output", str(output)], name="stand_in") as stand_in:
        assert stand_in.wait(timeout=HANG_GUARD_S) == 0, stand_in.output() + controller.output()
        assert controller.stop() == 0 and trajectory.stop() == 0, controller.output()
    assert "too low for law" not in controller.stderr, "prediction makes the delayed loop stable: no warning"
    run = np.load(output)
    steps = round(DURATION_S / 0.0005)
    assert run["q"].shape == (steps, 2) and np.isfinite(run["q"]).all()
    # The stand-in's loop is the offline run with the forward controller's period of delay, bit for bit ...
    delayed = run_offline(stand_in_parameters(law, DURATION_S))
    np.testing.assert_array_equal(run["q"], delayed.q)
    np.testing.assert_array_equal(run["tau"], delayed.tau)
    assert not run["tau"][0].any() and run["tau"][1].any()   # zero until the first command is written
    # ... and tracks like the undelayed lockstep run: RMS error after 1 s within 25 %.
    undelayed = run_offline(experiment_parameters(law=law, duration_s=DURATION_S))
    zero = np.zeros_like(run["q"])
    measured = tracking_metrics(run["t_ns"] * 1e-9, run["q"] - undelayed.q_d, zero, run["tau"])
    reference = tracking_metrics(undelayed.t, undelayed.q - undelayed.q_d, zero, undelayed.tau)
    for joint, (rms, bar) in enumerate(zip(measured["rms_error_after_transient"],
                                           reference["rms_error_after_transient"], strict=True)):
        assert rms <= 1.25 * bar, f"joint {joint + 1}: RMS e after 1 s {rms:.5f} rad vs {bar:.5f} undelayed"
