"""A user's own URDF and parameter files through the CLIs and a node, as subprocesses (issue 22,
items 1-3): defaults that follow the model, every problem of a config in one line naming each
parameter, wrong types and misspelt sections refused before any node starts, the gains template,
and a ``make demo`` that can be repeated."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from robust_pid_control.core.config import load_parameter_file

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TIMEOUT_S = 600


def run(executable, *args, cwd):
    return subprocess.run([str(BIN / executable), *args], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S)


def one_error_line(result, executable, *fragments):
    """The single ``<executable>: error: ...`` line of a refused run (exit 2, no traceback)."""
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{executable}: error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture
def user_dir(tmp_path):
    """A directory holding my2link.urdf: the paper's arm with joints named shoulder and elbow."""
    text = (ROOT / "urdf" / "two_link_paper.urdf").read_text()
    (tmp_path / "my2link.urdf").write_text(text.replace('"joint1"', '"shoulder"').replace('"joint2"', '"elbow"'))
    return tmp_path


def write(directory, name, text):
    (directory / name).write_text(text)
    return name


def test_simulate_runs_a_users_urdf_with_the_defaults_sized_to_its_model(user_dir):
    # phi and p_hat0 were the paper arm's 3 entries for a model of 20 parameters
    result = run("simulate", "--robot", "my2link.urdf", "--duration", "0.2", "--json", cwd=user_dir)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["joints"] == ["shoulder", "elbow"]


def test_every_problem_of_a_config_is_reported_in_one_line(user_dir):
    config = write(user_dir, "sizes.yaml", "controller:\n  ros__parameters:\n    kd: [1.0]\n    ki: [3.0, 4.0, 5.0]\n"
                                           "    phi: [1.0, 2.0]\n    p_hat0: [1.0]\n")
    one_error_line(run("simulate", "--robot", "my2link.urdf", "--config", config, cwd=user_dir), "simulate",
                   "kd = [1.0]: must have 2 entries", "ki = [3.0, 4.0, 5.0]: must have 2 entries",
                   "phi has 2 entries: give 20", "p_hat0 = [1.0]: must have 20 entries")


BAD_FILES = [
    ("/**/controller:\n  ros__parameters:\n    gamma: five\n", "controller: gamma = 'five': must be of type double"),
    ("controller:\n  ros__parameters:\n    kp: [1000.0, '400']\n",
     "controller: kp = [1000.0, '400']: must be of type double[]"),
    ("controler:\n  ros__parameters:\n    gamma: 4.0\n",
     "section 'controler' is for no node of robust_pid_control"),
]


@pytest.mark.parametrize("executable", ["simulate", "experiment"])
@pytest.mark.parametrize(("text", "expected"), BAD_FILES)
def test_a_wrong_type_or_a_misspelt_section_is_refused_naming_it_before_any_node_starts(tmp_path, executable,
                                                                                       text, expected):
    config = write(tmp_path, "bad.yaml", text)
    extra = ["--law", "pd_gravity", "--no-plots", "--output", "out"] if executable == "experiment" else []
    line = one_error_line(run(executable, "--config", config, *extra, cwd=tmp_path), executable,
                          f"parameter file {config}: ", expected)
    if "controler" in text:
        assert line.endswith("did you mean 'controller'?")
    assert not (tmp_path / "out" / "logs").exists()         # no node was started


def test_experiment_runs_a_users_urdf_with_the_trajectory_on_its_joints(user_dir, ros_domain):
    # The trajectory's joint_names were joint1, joint2: the controller refused the reference and
    # experiment waited 30 s for it elsewhere.
    config = write(user_dir, "gains.yaml", "controller:\n  ros__parameters:\n    law: adaptive_pd_known\n")
    result = run("experiment", "--robot", "my2link.urdf", "--config", config, "--law", "adaptive_pd_known",
                 "--duration", "0.2", "--no-plots", "--output", "out", cwd=user_dir)
    assert result.returncode == 0, result.stdout + result.stderr
    written = load_parameter_file(user_dir / "out" / "params" / "adaptive_pd_known.yaml")
    assert written["trajectory"]["joint_names"] == ["shoulder", "elbow"]


def test_experiment_refuses_a_trajectory_on_other_joints_before_any_node_starts(user_dir):
    config = write(user_dir, "other.yaml", "trajectory:\n  ros__parameters:\n    joint_names: [a, b]\n")
    one_error_line(run("experiment", "--robot", "my2link.urdf", "--config", config, "--law", "pd_gravity",
                       "--no-plots", "--output", "out", cwd=user_dir), "experiment",
                   "trajectory: joint_names = ['a', 'b']: must be the controller's model's joints "
                   "['shoulder', 'elbow']")
    assert not (user_dir / "out" / "logs").exists()


def test_a_wrongly_typed_value_in_a_later_params_file_stops_the_node_naming_it(tmp_path, ros_domain):
    # rcl keeps the first file's gamma 5.0 when the second has another type: the node ran with it.
    bad = write(tmp_path, "bad.yaml", "/**/controller:\n  ros__parameters:\n    gamma: five\n")
    result = run("controller", "--ros-args", "--params-file", str(ROOT / "config" / "robust_adaptive_pid_known.yaml"),
                 "--params-file", bad, cwd=tmp_path)
    one_error_line(result, "controller", "gamma = 'five': must be of type double (in --params-file bad.yaml)")


def test_gains_template_writes_a_commented_file_sized_to_the_urdf_that_simulate_runs(tmp_path):
    urdf = tmp_path / "three.urdf"
    urdf.write_text((ROOT / "urdf" / "three_link_planar.urdf").read_text())
    written = run("gains_template", "--robot", "three.urdf", "--output", "gains.yaml", cwd=tmp_path)
    assert written.returncode == 0, written.stderr
    text = (tmp_path / "gains.yaml").read_text()
    assert "# K_P diagonal, one per joint" in text and "30 model parameters" in text
    sections = load_parameter_file(tmp_path / "gains.yaml")
    assert len(sections["controller"]["kp"]) == len(sections["arm_sim"]["initial_position"]) == 3
    assert len(sections["trajectory"]["cosine.amplitude"]) == 3
    result = run("simulate", "--robot", "three.urdf", "--config", "gains.yaml", "--duration", "0.2", "--json",
                 cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["joints"] == ["joint1", "joint2", "joint3"]
    one_error_line(run("gains_template", "--robot", "three.urdf", "--output", "gains.yaml", cwd=tmp_path),
                   "gains_template", "gains.yaml: exists")


def test_make_demo_can_be_run_twice(tmp_path, ros_domain):
    """The Makefile's demo recipe, shortened by DEMO_ARGS (later options win) to one short law."""
    output = tmp_path / "demo"
    command = ["make", "--no-print-directory", "-C", str(ROOT), "-o", f"{sys.prefix}/.installed", f"VENV={sys.prefix}",
               "demo", f"DEMO_ARGS=--law pd_gravity --duration 0.2 --no-plots --output {output}"]
    for attempt in (1, 2):
        result = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)
        assert result.returncode == 0, f"run {attempt}:\n{result.stdout}{result.stderr}"
    assert (output / "pd_gravity" / "metadata.yaml").exists()
