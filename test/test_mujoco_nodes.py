"""arm_sim on a MuJoCo plant (plant.engine: mujoco) as a real process: the lockstep loop with the
trajectory and controller nodes equals the offline ``simulate --plant mujoco`` run bit for bit —
the UR5 with its shipped joint effects (armature, damping, Coulomb friction: MuJoCo's constraint
solver, warm-started from the previous step) and its unknown payload."""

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

pytest.importorskip("mujoco", reason="mujoco is optional (plant.engine: mujoco): pip install mujoco")

from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.cli.experiment import params_file_text
from robust_pid_control.core.config import loop_parameters
from robust_pid_control.core.offline import experiment_parameters, run_offline

DURATION_S = 1.0
STEPS = round(DURATION_S * 1e9 / PERIOD_NS)


@pytest.mark.parametrize(("robot", "law"), [("ur5", "robust_adaptive_pid_known"), (None, "adaptive_pd_known")])
def test_lockstep_run_on_mujoco_reproduces_simulate_plant_mujoco(ros_domain, tmp_path, robot, law):
    parameters = loop_parameters(experiment_parameters(law, [], DURATION_S, None, robot, plant="mujoco"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(parameters)
    files = {}
    for node in ("arm_sim", "controller", "trajectory"):
        files[node] = tmp_path / f"{node}.yaml"
        values = dict(parameters[node])
        if node == "arm_sim":
            values.update({"min_subscribers": 2, "start_timeout": 0.0})
        files[node].write_text(params_file_text({node: values}))
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, collect_qos(), state_tuple)
        with start_node(TRAJECTORY, params_file=files["trajectory"]) as trajectory, \
                start_node(CONTROLLER, params_file=files["controller"]) as controller, \
                start_node(ARM_SIM, params_file=files["arm_sim"]) as arm:
            status = arm.wait(timeout=180)
            assert status == 0, arm.output()
            session.wait_until(lambda: any(s[0] == STEPS * PERIOD_NS for s in states), 20, "the last state")
            assert trajectory.stop() == 0 and controller.stop() == 0, trajectory.output() + controller.output()
    received = first_per_stamp(states)
    assert [s[0] for s in received] == [k * PERIOD_NS for k in range(STEPS + 1)]
    q, qd, effort = (np.array([s[i] for s in received]) for i in (1, 2, 3))
    assert np.abs(q[-1] - q[0]).max() > 0.05            # the arm moved
    assert np.array_equal(q, np.vstack([log.q, log.final_q]))
    assert np.array_equal(qd, np.vstack([log.qd, log.final_qd]))
    assert np.array_equal(effort[1:], log.tau)
