"""simulate --render (analysis/render.py): offscreen MuJoCo frames of a run written by imageio — the
arm and a ghost at the reference pose differ where the run's tracking error does, and bad paths or
a missing GL context are one line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robust_pid_control.core.kernels import default_cache_dir

pytest.importorskip("mujoco", reason="mujoco is optional: pip install mujoco")
imageio = pytest.importorskip("imageio.v2", reason="imageio is optional: pip install imageio")

BIN = Path(sys.executable).parent


def simulate(*args, env=None):
    return subprocess.run([str(BIN / "simulate"), "--law", "pd_gravity", "--duration", "0.5", *args],
                          capture_output=True, text=True, timeout=240, env=env)


def orange_pixels(frame):
    """The arm: red well above blue."""
    red, blue = frame[..., 0].astype(int), frame[..., 2].astype(int)
    return int((red > blue + 80).sum())


def blue_pixels(frame):
    """The translucent ghost: blue well above red."""
    red, blue = frame[..., 0].astype(int), frame[..., 2].astype(int)
    return int((blue > red + 40).sum())


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_render_writes_one_frame_per_30th_of_a_second_with_arm_and_ghost(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    result = simulate("--render", str(path))
    assert result.returncode == 0, result.stderr
    frames = [np.asarray(frame) for frame in imageio.mimread(str(path), memtest=False)]
    assert len(frames) == 15                       # 0.5 s at 30 frames/s
    first = frames[0]
    # At t = 0 the paper arm starts 0.6 rad from the reference (q(0) = (0.6, 0.3), q_d(0) = (1, 1)):
    # both are drawn, apart. Late in the run they overlap more: fewer ghost pixels show.
    assert orange_pixels(first) > 200 and blue_pixels(first) > 200
    assert blue_pixels(frames[-1]) < blue_pixels(first)


def test_render_refuses_another_format_before_running():
    result = simulate("--render", "run.avi")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["simulate: error: --render run.avi: must end in .mp4 or .gif"]


def test_render_without_a_gl_context_names_the_mujoco_gl_to_try(tmp_path):
    # No GL anywhere, but the numba cache kept: without it this run compiled every kernel anew (30 s).
    env = {"MUJOCO_GL": "osmesa", "PATH": "", "PYOPENGL_PLATFORM": "osmesa", "LD_LIBRARY_PATH": str(tmp_path),
           "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR") or default_cache_dir()}
    result = simulate("--render", str(tmp_path / "run.gif"), env=env)
    if result.returncode == 0:
        pytest.skip("OSMesa is installed here: no failing GL context to test")
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert lines[-1].startswith("simulate: error: ") and "MUJOCO_GL=egl" in lines[-1]


def test_analyze_renders_a_bag_of_a_mujoco_run_as_simulate_renders_the_run(tmp_path):
    """The bag's recorded config gives the arm (robot, plant) and its states and reference the frames:
    the same frames as simulate --render of the same run."""
    result = simulate("--plant", "mujoco", "--output", str(tmp_path / "bags"), "--render", str(tmp_path / "sim.gif"),
                      "--json")
    assert result.returncode == 0, result.stderr
    bag = json.loads(result.stdout)["bag"]
    analyzed = subprocess.run([str(BIN / "analyze"), bag, "--render", str(tmp_path / "bag.gif")],
                              capture_output=True, text=True, timeout=240)
    assert analyzed.returncode == 0, analyzed.stderr
    from_bag, from_run = (imageio.mimread(str(tmp_path / name), memtest=False) for name in ("bag.gif", "sim.gif"))
    assert len(from_bag) == len(from_run) == 15
    assert all(np.array_equal(a, b) for a, b in zip(from_bag, from_run, strict=True))
