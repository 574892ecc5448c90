"""core.config: parameter files (--params-file layout) into node parameters, and the builders."""

import pytest

from robust_pid_control.core import config
from robust_pid_control.core.laws import GainError

pytestmark = pytest.mark.core


def write(tmp_path, text):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_file_values_override_defaults_and_nested_names_are_dotted(tmp_path):
    path = write(tmp_path, "controller:\n  ros__parameters:\n    law: adaptive_pd_known\n    kp: [10.0, 20.0]\n"
                           "arm_sim:\n  ros__parameters:\n    plant:\n      m2: 1.5\n    disturbance:\n"
                           "      type: none\n")
    controller = config.node_parameters("controller", [path])
    assert controller["law"] == "adaptive_pd_known" and controller["kp"] == [10.0, 20.0]
    assert controller["kd"] == [180.0, 150.0]                        # untouched default, eq. (45)
    arm = config.arm_setup(config.node_parameters("arm_sim", [path]))
    assert arm.model.m2 == 1.5 and type(arm.disturbance).__name__ == "NoDisturbance"


def test_all_nodes_section_applies_to_every_node_and_later_files_win(tmp_path):
    first = write(tmp_path, "/**:\n  ros__parameters:\n    control_period: 0.00025\n")
    second = tmp_path / "second.yaml"
    second.write_text("controller:\n  ros__parameters:\n    control_period: 0.0001\n")
    assert config.node_parameters("arm_sim", [first])["control_period"] == 0.00025
    assert config.node_parameters("controller", [first, second])["control_period"] == 0.0001


def test_an_all_nodes_entry_no_node_has_is_rejected_and_other_nodes_entries_pass(tmp_path):
    """``/**`` may set another node's parameter (the recorder's ``bag_name``, the trajectory's
    ``reference.type``) but a name no node has — a typo — fails, with the closest real name."""
    shared = write(tmp_path, "/**:\n  ros__parameters:\n    bag_name: run1\n    reference.type: cosine\n"
                             "    use_sim_time: true\n")
    assert config.node_parameters("controller", [shared])["law"] == "robust_adaptive_pid_known"
    typo = write(tmp_path, "/**:\n  ros__parameters:\n    contrl_period: 0.001\n")
    for node in config.NODE_PARAMETERS:
        with pytest.raises(ValueError, match=r"section /\*\* sets 'contrl_period', which no node of "
                                             r"robust_pid_control has; did you mean 'control_period'\?"):
            config.node_parameters(node, [typo])


def test_the_recorders_parameter_names_in_core_are_the_recorders():
    pytest.importorskip("rclpy")
    from robust_pid_control.nodes.recorder import PARAMETERS

    assert set(config.RECORDER_PARAMETER_NAMES) == set(PARAMETERS)


def test_unknown_parameter_in_a_file_is_rejected_naming_it(tmp_path):
    path = write(tmp_path, "controller:\n  ros__parameters:\n    kpp: [1.0, 2.0]\n")
    with pytest.raises(ValueError, match=r"controller has no parameter 'kpp'; valid: .*kp"):
        config.node_parameters("controller", [path])


@pytest.mark.parametrize("text, message", [
    ("controller: [1, 2\n", "is not valid YAML"),
    ("- 1\n- 2\n", "expected 'node_name: ros__parameters"),
    ("controller:\n  law: x\n", "section 'controller' has no 'ros__parameters'"),
])
def test_malformed_files_are_rejected(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        config.load_parameter_file(write(tmp_path, text))


def test_missing_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match=r"cannot read parameter file"):
        config.load_parameter_file(tmp_path / "absent.yaml")


def test_builders_name_the_bad_parameter():
    arm = config.defaults(config.ARM_SIM)
    with pytest.raises(ValueError, match=r"disturbance.type = 'wind': must be one of"):
        config.arm_setup({**arm, "disturbance.type": "wind"})
    with pytest.raises(ValueError, match=r"plant.r1 = 0.0: must be a finite number > 0"):
        config.arm_setup({**arm, "plant.r1": 0.0})
    with pytest.raises(ValueError, match=r"rk4_substeps = 0"):
        config.arm_setup({**arm, "rk4_substeps": 0})
    with pytest.raises(ValueError, match=r"initial_position = .*must have 2 entries"):
        config.arm_setup({**arm, "initial_position": [0.1]})
    controller = config.defaults(config.CONTROLLER)
    with pytest.raises(GainError, match=r"unknown law; valid"):
        config.law_from({**controller, "law": "nope"})
    with pytest.raises(ValueError, match=r"effort_limit = .*> 0"):
        config.controller_checks({**controller, "effort_limit": [0.0, 1.0]})
    trajectory = config.defaults(config.TRAJECTORY)
    with pytest.raises(ValueError, match=r"sample_period = .*<= duration"):
        config.trajectory_from({**trajectory, "sample_period": 20.0})


def test_defaults_are_the_papers_experiment():
    arm = config.arm_setup(config.defaults(config.ARM_SIM))
    assert arm.initial_position == [0.6, 0.3] and arm.period_ns == 500_000
    assert (arm.model.r1, arm.model.r2, arm.model.m1, arm.model.m2) == (1.0, 0.8, 0.5, 0.5)
    law = config.law_from(config.defaults(config.CONTROLLER))
    assert law.name == "robust_adaptive_pid_known" and law.labels[-1] == "lyapunov"
    trajectory = config.trajectory_from(config.defaults(config.TRAJECTORY))
    assert trajectory.duration_ns == 10_000_000_000


def test_spin_wait_must_be_shorter_than_the_period_only_in_real_time():
    fast = {**config.defaults(config.ARM_SIM), "control_period": 1e-4}    # 10 kHz, default spin_wait 0.2 ms
    assert config.arm_setup(fast).period_ns == 100_000                     # lockstep never spins
    with pytest.raises(ValueError, match=r"realtime.spin_wait = 0.0002: must be >= 0 s and shorter than"):
        config.arm_setup({**fast, "mode": "realtime"})
    with pytest.raises(ValueError, match=r"realtime.spin_wait = -1.0"):
        config.arm_setup({**fast, "realtime.spin_wait": -1.0})


@pytest.mark.parametrize("margin", [-0.001, float("nan"), float("inf")])
def test_a_delay_margin_must_be_a_finite_number_of_seconds_at_least_zero(margin):
    with pytest.raises(ValueError, match=r"realtime.delay_margin = .*: must be a finite number >= 0 s"):
        config.arm_setup({**config.defaults(config.ARM_SIM), "realtime.delay_margin": margin})


def test_a_setting_only_an_adaptive_law_reads_is_refused_under_a_reference_law_too():
    """A later switch to an adaptive law must not be the first to say: bregman on the paper's
    closed-form arm is refused while pd_gravity runs."""
    parameters = {**config.defaults(config.CONTROLLER), "law": "pd_gravity", "adaptation": "bregman"}
    with pytest.raises(config.GainError, match=r"adaptation = 'bregman' needs barycentric parameters"):
        config.law_from(parameters)


def test_an_empty_list_in_a_later_file_overrides_an_earlier_value(tmp_path):
    """What the launch merges for its nodes: rcl alone reads ``p_hat0: []`` as "not set"."""
    first = write(tmp_path, "controller:\n  ros__parameters:\n    p_hat0: [0.0, 0.0, 0.0]\n")
    second = tmp_path / "second.yaml"
    second.write_text("/**/controller:\n  ros__parameters:\n    p_hat0: []\n")
    assert config.node_parameters("controller", [first, second])["p_hat0"] == []


def test_every_problem_of_every_file_and_section_is_in_one_message(tmp_path):
    path = write(tmp_path, "arm_sim:\n  ros__parameters:\n    rk4_substeps: 1.5\ncontroller:\n  ros__parameters:\n"
                           "    gamma: five\n    kpp: 1\ntrajectry:\n  ros__parameters:\n    duration: 1.0\n")
    with pytest.raises(ValueError) as error:
        config.node_parameters("trajectory", [path])
    message = str(error.value)
    assert message.startswith(f"parameter file {path}: arm_sim: rk4_substeps = 1.5: must be of type integer; ")
    assert "controller: gamma = 'five': must be of type double; controller has no parameter 'kpp'" in message
    assert message.endswith("did you mean 'trajectory'?")
