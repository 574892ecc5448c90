"""``simulate --robot NAME|FILE.urdf``: the shipped robots by name, a user's URDF by path, the
paper arm's URDF equal to the built-in run, and every bad URDF as one line with exit 2."""

import json
import subprocess
import sys

import pytest

from robust_pid_control.core.robots import robot_urdf_path


def simulate(*args):
    return subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", *args],
                          capture_output=True, text=True, timeout=300)


def _one_error_line(result, *fragments):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("simulate: error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0]
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("law", ["pd_gravity", "computed_torque"])
def test_paper_urdf_by_name_equals_the_builtin_run(law):
    urdf = simulate("--robot", "two_link_paper", "--law", law, "--duration", "3", "--json")
    builtin = simulate("--law", law, "--duration", "3", "--json")
    assert urdf.returncode == builtin.returncode == 0, urdf.stderr + builtin.stderr
    a, b = json.loads(urdf.stdout)["metrics"], json.loads(builtin.stdout)["metrics"]
    for name in ("rms_error", "max_error_after_transient", "iae", "rms_torque", "max_torque"):
        assert a[name] == pytest.approx(b[name], rel=0, abs=1e-9), name


def test_ur5_by_name_reports_its_joints_and_60_parameters():
    result = simulate("--robot", "ur5", "--law", "adaptive_pd_known", "--duration", "1.5", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["joints"][0] == "shoulder_pan_joint" and len(summary["joints"]) == 6
    assert len(summary["metrics"]["parameter_true"]) == 60
    assert "warning" not in result.stderr


def _config_file(tmp_path, gains=True):
    """A 3-joint user URDF's configuration: the gains of config/robots/three_link_planar/ (unless
    not ``gains``), its initial state and disturbance, and a reference for its joints."""
    path = tmp_path / "my_arm.yaml"
    controller = ("/**/controller:\n  ros__parameters:\n    kp: [800.0, 400.0, 100.0]\n    kd: [80.0, 40.0, 10.0]\n"
                  f"    phi: {[5.0] * 30}\n    p_hat0: {[0.0] * 30}\n")
    path.write_text((controller if gains else "")
                    + "/**/arm_sim:\n  ros__parameters:\n    initial_position: [0.7, -0.3, 0.5]\n"
                    "    initial_velocity: [0.0, 0.0, 0.0]\n    disturbance: {constant: [1.0, 1.0, 1.0]}\n"
                    "/**/trajectory:\n  ros__parameters:\n    joint_names: [joint1, joint2, joint3]\n"
                    "    cosine: {amplitude: [0.3, 0.3, 0.3], omega: [1.0, 1.0, 1.0], offset: [0.5, -0.5, 0.3], "
                    "phase: [0.0, 0.0, 0.0]}\n")
    return path


def test_a_user_urdf_by_path_runs_with_gains_from_config(tmp_path):
    urdf = tmp_path / "my_arm.urdf"
    urdf.write_text(robot_urdf_path("three_link_planar").read_text())
    result = simulate("--robot", str(urdf), "--config", str(_config_file(tmp_path)), "--law",
                      "robust_adaptive_pid_known", "--duration", "2", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["joints"] == ["joint1", "joint2", "joint3"]
    assert max(summary["metrics"]["max_error_after_transient"]) < 0.05


def test_a_user_urdf_without_gains_names_the_joints(tmp_path):
    urdf = tmp_path / "my_arm.urdf"
    urdf.write_text(robot_urdf_path("three_link_planar").read_text())
    _one_error_line(simulate("--robot", str(urdf), "--config", str(_config_file(tmp_path, gains=False))),
                    "must have 3 entries (one per joint (joint1, joint2, joint3)), got 2")


@pytest.mark.parametrize(("text", "fragment"), [
    ("<robot name='x'><link name='a'>", "does not parse"),
    ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'><parent link='a'/>"
     "<child link='b'/></joint></robot>", "joint 'j' is floating: only fixed-base arms are supported"),
])
def test_a_bad_urdf_is_one_line_and_exit_2(tmp_path, text, fragment):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text)
    _one_error_line(simulate("--robot", str(urdf)), fragment, "bad.urdf")


def test_a_missing_urdf_and_an_unknown_name_are_one_line(tmp_path):
    _one_error_line(simulate("--robot", str(tmp_path / "none.urdf")), "cannot read URDF file", "none.urdf")
    _one_error_line(simulate("--robot", "ur10"), "robot = 'ur10': not a shipped robot (two_link_paper, "
                    "three_link_planar, ur5, panda) nor a URDF file path")
