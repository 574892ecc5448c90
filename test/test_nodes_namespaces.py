"""A namespace moves a whole loop: two loops (arm_sim, trajectory, controller, recorder) under
``-r __ns:=/arm1`` and ``/arm2`` run side by side on one ROS domain, each records only its own
topics (``/arm1/joint_states``, ...), and each bag analyzes to the offline run of its own law —
which fails if a controller answers the other arm or a recorder mixes the loops."""

import warnings

import numpy as np
import pytest
from node_helpers import NodeProcess, node_command

from robust_pid_control import interface
from robust_pid_control.analysis.run import RunError, load_run
from robust_pid_control.bag import messages
from robust_pid_control.bag.reader import read_bag
from robust_pid_control.bag.writer import BagWriter
from robust_pid_control.core.offline import experiment_parameters, run_offline

DURATION_S = 1.0
LOOPS = {"/arm1": "robust_adaptive_pid_known", "/arm2": "pd_gravity"}


def start(module, namespace, parameters):
    command = [*node_command(f"robust_pid_control.nodes.{module}", parameters), "-r", f"__ns:={namespace}"]
    return NodeProcess(command, name=f"{namespace}/{module}")


def test_two_namespaced_loops_run_side_by_side_and_record_only_their_own_topics(ros_domain, tmp_path):
    processes = {}
    try:
        for namespace, law in LOOPS.items():
            # Wall-time log times: both arms publish the one global /clock, so sim time would mix them.
            recorder = processes[namespace, "recorder"] = start("recorder", namespace, {
                "output_directory": str(tmp_path), "bag_name": namespace.strip("/")})
            recorder.wait_for_line(r"recording \d+ topics", 60)
            processes[namespace, "trajectory"] = start("trajectory", namespace, {"duration": DURATION_S})
            processes[namespace, "controller"] = start("controller", namespace, {"law": law,
                                                                               "min_command_subscribers": 2})
        for namespace in LOOPS:  # only now: each arm needs its own controller and recorder (2 subscribers)
            processes[namespace, "arm_sim"] = start("arm_sim", namespace, {"duration": DURATION_S,
                                                                           "min_subscribers": 2})
        for namespace in LOOPS:
            arm = processes[namespace, "arm_sim"]
            assert arm.wait(timeout=180) == 0, arm.output()
        # The recorders last, as experiment stops them: a controller still flushing its last
        # commands to a stopped recorder loses them from the bag (seen: 84 of 2001 commands missing).
        for key, process in sorted(processes.items(), key=lambda item: item[0][1] == "recorder"):
            if key[1] != "arm_sim":
                assert process.stop() == 0, process.output()
        for namespace in LOOPS:  # the log lines name the namespaced topics
            assert f"waiting for {namespace}/joint_trajectory" in processes[namespace, "controller"].stderr
            assert f"publishing {namespace}/joint_states" in processes[namespace, "arm_sim"].stderr
            assert f"trajectory on {namespace}/joint_trajectory:" in processes[namespace, "trajectory"].stderr
    finally:
        for process in processes.values():
            process.kill()

    for namespace, law in LOOPS.items():
        bag = tmp_path / namespace.strip("/")
        loop_topics = {topic for topic in read_bag(bag).topics if topic != interface.CLOCK_TOPIC}
        assert loop_topics == {interface.in_namespace(name, namespace) for name in interface.LOOP_NAMES
                               if name != interface.CLOCK}, loop_topics
        run = load_run(bag)
        assert run.law == law and set(run.parameters) == {"arm_sim", "controller", "trajectory"}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            offline = run_offline(experiment_parameters(law=law, duration_s=DURATION_S))
        np.testing.assert_array_equal(run.t_ns, offline.t_ns)
        np.testing.assert_array_equal(run.q, offline.q)  # lockstep = the offline run, bit for bit


def test_a_bag_with_the_loops_of_two_namespaces_is_refused_naming_them(tmp_path):
    with BagWriter(tmp_path, "two_loops") as bag:
        for namespace in ("/arm1", "/arm2"):
            topic = interface.in_namespace(interface.JOINT_STATES, namespace)
            bag.add_topic(topic, interface.TOPIC_TYPES[interface.JOINT_STATES_TOPIC])
            bag.write(topic, messages.joint_state_cdr(0, ["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0]), 0, 0)
    with pytest.raises(RunError, match=r"several namespaces \(/arm1, /arm2\)"):
        load_run(bag.path)
