"""ament_python build of robust_pid_control (colcon on ROS 2 Jazzy, or pip standalone)."""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "robust_pid_control"

# Executable name -> entry point; `ros2 run robust_pid_control <name>` on a ROS install.
EXECUTABLES = {
    "arm_sim": "robust_pid_control.entry_points:arm_sim",
    "controller": "robust_pid_control.entry_points:controller",
    "trajectory": "robust_pid_control.entry_points:trajectory",
    "recorder": "robust_pid_control.entry_points:recorder",
    "simulate": "robust_pid_control.cli.simulate:main",
    "analyze": "robust_pid_control.cli.analyze:main",
    "experiment": "robust_pid_control.cli.experiment:main",
    "sweep": "robust_pid_control.cli.sweep:main",
    "gains_template": "robust_pid_control.cli.gains_template:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        *((f"share/{PACKAGE}/config/robots/{Path(d).name}", glob(f"{d}/*.yaml"))
          for d in sorted(glob("config/robots/*"))),
        (f"share/{PACKAGE}/config/sweeps", glob("config/sweeps/*.yaml")),
        (f"share/{PACKAGE}/config/realtime", glob("config/realtime/*.yaml")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    # The ROS 2 wheels (rclpy, message packages) are deliberately absent: a ROS install
    # provides them, and the standalone set-up installs them from requirements-ros.txt.
    # pin (Pinocchio) and example-robot-data: the URDF models (core/urdf_model.py, core/robots.py).
    # numba: the compiled kernels of core/kernels/ (python3-numba on a ROS install).
    install_requires=["setuptools", "numpy", "numba", "pyyaml", "matplotlib", "mcap", "mcap-ros2-support",
                      "zstandard", "lz4", "pin", "example-robot-data", "pillow"],
    # sweep writes Parquet (pyarrow); --ray needs ray. Both optional: sweep says how to install them.
    # plant.engine: mujoco needs mujoco; --render mujoco and imageio (+ its ffmpeg for .mp4). Optional too.
    extras_require={"sweep": ["pyarrow"], "ray": ["pyarrow", "ray"], "mujoco": ["mujoco"],
                    "render": ["mujoco", "imageio", "imageio-ffmpeg"],
                    "test": ["pytest", "pytest-xdist", "hypothesis", "rosbags", "catkin_pkg",
                             "colcon-common-extensions", "ruff", "pyarrow", "ray"]},
    zip_safe=True,
    maintainer="robust_pid_control maintainers",
    maintainer_email="maintainers@robust-pid-control.invalid",
    description="Robust adaptive PID control of robot manipulators (Xu & Qiao 2013) for ROS 2",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()]},
)
