"""Figures of URDF robots read on a screen: driven as the user does (``simulate --robot … --output``,
then ``analyze --plots``, both as subprocesses), the PNGs are screen-sized, the Panda's 70 and
the UR5's 60 estimates are two panels (error per link, final values), and the torque panels draw
the effort limits of the URDF (read here from the URDF file itself) where the torque reaches them."""

import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import matplotlib.image
import numpy as np
import pytest

from robust_pid_control.analysis.figures import run_figures
from robust_pid_control.analysis.run import load_run
from robust_pid_control.core.robots import ROBOTS, share_file

LAW = "adaptive_pd_known"
MAX_WIDTH, MAX_HEIGHT = 1300, 1800  # px as written: a screen's width, a short scroll
JOINTS = {"ur5": 6, "panda": 7}


def _run(module, *argv):
    result = subprocess.run([sys.executable, "-m", f"robust_pid_control.cli.{module}", *map(str, argv)],
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture(scope="module", params=list(JOINTS))
def robot_run(request, tmp_path_factory):
    directory = tmp_path_factory.mktemp(request.param)
    _run("simulate", "--robot", request.param, "--law", LAW, "--duration", "0.3", "--output", directory)
    _run("analyze", directory / LAW, "--plots", directory / "figures")
    return request.param, directory / LAW, directory / "figures"


def urdf_effort_limits(robot, joint_names):
    """<limit effort> of each joint, parsed from the robot's URDF file."""
    root = ElementTree.parse(share_file(ROBOTS[robot].package, ROBOTS[robot].path)).getroot()
    limits = {joint.get("name"): float(joint.find("limit").get("effort")) for joint in root.iter("joint")
              if joint.find("limit") is not None}
    return np.array([limits[name] for name in joint_names])


def test_every_figure_is_written_at_a_size_that_fits_a_screen(robot_run):
    _, _, figures = robot_run
    paths = sorted(figures.glob("*.png"))
    assert {path.stem for path in paths} == {f"{LAW}_{name}" for name in          # consistency: P̂ barycentric
                                             ("tracking", "errors", "torques", "estimates", "consistency", "lyapunov")}
    for path in paths:
        height, width = matplotlib.image.imread(path).shape[:2]
        assert width <= MAX_WIDTH and height <= MAX_HEIGHT, (path.name, width, height)


def test_a_long_estimate_is_one_error_line_per_link_and_the_final_values_against_the_truth(robot_run):
    robot, bag, _ = robot_run
    run = load_run(bag)
    n = JOINTS[robot]
    figure = run_figures(run)["estimates"]
    over_time, final = figure.axes
    assert len(over_time.lines) == n + 1                 # each link, and all of P̂
    # P̂(0) = 0: every relative error ‖p̂ − p‖ / ‖p‖ starts at 1
    assert all(line.get_ydata()[0] == pytest.approx(1.0) for line in over_time.lines)
    estimates, truth = final.lines[:2]
    assert len(estimates.get_xdata()) == 10 * n
    np.testing.assert_array_equal(truth.get_ydata(), run.parameter_true)
    assert [label.get_text() for label in final.get_xticklabels()] == [f"link {j + 1}" for j in range(n)]


def test_torque_panels_draw_the_urdfs_effort_limits_where_the_torque_reaches_them(robot_run):
    robot, bag, _ = robot_run
    run = load_run(bag)
    limits = urdf_effort_limits(robot, run.joint_names)
    figure = run_figures(run)["torques"]
    at_limit = 0
    panels = {ax.get_title().split(")")[0] + ")": ax for ax in figure.axes if ax.get_visible()}
    assert len(panels) == JOINTS[robot]
    for j, joint in enumerate(run.joint_names):
        ax = panels[f"link {j + 1} ({joint})"]
        levels = sorted(line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--")
        if np.abs(run.tau[:, j]).max() >= limits[j] / 1.5:
            assert levels == [-limits[j], limits[j]]
            low, high = ax.get_ylim()
            assert low < -limits[j] and high > limits[j]
            at_limit += np.abs(run.tau[:, j]).max() == limits[j]
        else:
            assert levels == [] and f"±{limits[j]:.4g} N·m limit off scale" in ax.get_title()
    assert at_limit >= 1  # the run saturates somewhere, as the user saw
    assert "effort limit ±τ_max" in [text.get_text() for text in figure.legends[0].get_texts()]
