"""Thin rclpy adapters between topics/parameters and ``robust_pid_control.core``."""
