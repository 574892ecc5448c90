"""Environment defaults every entry point applies before it touches ROS.

Kept free of rclpy so that it can run before ``rclpy.init`` reads the environment.
"""

import os
import sys
from pathlib import Path

# Variables through which a user chooses how DDS discovery behaves; if any is set we obey it.
DISCOVERY_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")


def apply_ros_defaults(environ=None):
    """Keep DDS discovery on loopback unless the user configured it, and find the ament index.

    * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless one of ``DISCOVERY_VARIABLES`` is set
      (the project's network rule: nothing leaves this machine by default).
    * ``AMENT_PREFIX_PATH`` gains this interpreter's prefix when that prefix holds an ament
      index (the standalone virtualenv with the ROS wheels), so message packages and this
      package's ``share/`` resolve without sourcing a setup script.
    """
    environ = os.environ if environ is None else environ
    if not any(environ.get(name) for name in DISCOVERY_VARIABLES):
        environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    prefix = sys.prefix
    if (Path(prefix) / "share" / "ament_index").is_dir():
        paths = [p for p in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
        if prefix not in paths:
            environ["AMENT_PREFIX_PATH"] = os.pathsep.join([*paths, prefix])
    return environ
