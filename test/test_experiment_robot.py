"""experiment --robot ur5: the lockstep ROS run of the UR5 (arm_sim and controller loading the URDF
by its ``robot`` name, joint names from the URDF) is the offline simulator's run, to the bit."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from robust_pid_control.analysis.run import load_run

BIN = Path(sys.executable).parent
LAW = "robust_adaptive_pid_known"


def run(command, timeout=600):
    """Run to completion; ``timeout`` only guards against a hang (a slow machine is no failure)."""
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def test_lockstep_ur5_run_equals_simulate(tmp_path):
    live = run([str(BIN / "experiment"), "--robot", "ur5", "--law", LAW, "--duration", "0.5", "--no-plots",
                "--output", str(tmp_path / "live")])
    assert live.returncode == 0, live.stdout + live.stderr
    offline = run([str(BIN / "simulate"), "--robot", "ur5", "--law", LAW, "--duration", "0.5",
                   "--output", str(tmp_path / "offline")])
    assert offline.returncode == 0, offline.stderr
    a, b = load_run(tmp_path / "live" / LAW), load_run(tmp_path / "offline" / LAW)
    assert a.joint_names == b.joint_names and a.joint_names[0] == "shoulder_pan_joint"
    assert a.q.shape == b.q.shape == (1000, 6)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd) and np.array_equal(a.tau, b.tau)
