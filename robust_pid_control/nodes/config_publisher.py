"""A node's parameters as JSON on ``interface.CONFIG_TOPIC`` (transient-local, reliable).

Published at start and after every accepted parameter change:
``{"node": "<fully qualified node name>", "stamp_ns": <sim time of the change>, "parameters": {...}}``
(``/controller``, ``/arm1/controller`` under a namespace).
Each node's writer keeps its own last sample, so a late recorder gets every node's current
configuration.
"""

import json

from std_msgs.msg import String

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import LATCHED_QOS


class ConfigPublisher:
    def __init__(self, node):
        self._node = node
        self._publisher = node.create_publisher(String, interface.CONFIG, LATCHED_QOS)

    def publish(self, parameters, stamp_ns=0):
        """Publish ``parameters`` (a {name: JSON-serializable value} dict) stamped ``stamp_ns``."""
        document = {"node": self._node.get_fully_qualified_name(), "stamp_ns": int(stamp_ns),
                    "parameters": dict(sorted(parameters.items()))}
        self._publisher.publish(String(data=json.dumps(document)))
