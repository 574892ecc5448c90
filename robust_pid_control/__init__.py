"""Robust adaptive PID control of robot manipulators (Xu & Qiao 2013) for ROS 2 Jazzy.

``robust_pid_control.core`` is the pure-numpy math (model, laws, references, disturbances,
simulation, metrics); ``nodes`` are thin rclpy adapters; ``bag`` reads and writes rosbag2 MCAP;
``analysis`` turns bags into tables and figures; ``cli`` holds the command-line entry points.
"""

__version__ = "0.1.0"
