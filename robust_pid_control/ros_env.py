"""Environment defaults every entry point applies before it touches ROS.

Kept free of rclpy so that it can run before ``rclpy.init`` reads the environment.
"""

import fcntl
import os
import sys
import tempfile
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


# Domain ids safe for Fast DDS's port mapping on Linux.
DOMAIN_IDS = range(1, 101)
_LOCK_DIR = Path(tempfile.gettempdir()) / "robust_pid_control_domain_locks"


def reserve_domain_id():
    """Reserve a ROS_DOMAIN_ID no other process of this project holds and no DDS participant on
    this machine uses; ``(domain_id, lock)``.

    The reservation is an ``flock`` on a file per id, so concurrent experiments and test runs
    on one machine never share a domain; it lasts until ``lock`` is closed (or the process ends).
    An id whose DDS ports are bound is skipped too: nodes that outlived their run (or the user's
    own) would otherwise talk to the next run on it."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % len(DOMAIN_IDS)
    bound = bound_udp_ports()
    for offset in range(len(DOMAIN_IDS)):
        domain_id = DOMAIN_IDS[(start + offset) % len(DOMAIN_IDS)]
        if any(port in bound for port in domain_ports(domain_id)):
            continue  # DDS participants live there (someone's nodes, or a run that outlived its lock)
        handle = open(_LOCK_DIR / f"{domain_id}.lock", "w")  # the open handle is the lock
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain_id, handle
    raise RuntimeError(f"all ROS domain ids {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} are in use")


def domain_ports(domain_id):
    """The UDP ports DDS participants of ``domain_id`` bind (RTPS port mapping: PB 7400 + DG 250·d,
    up to the next domain's base), discovery and user traffic alike."""
    base = 7400 + 250 * domain_id
    return range(base, base + 250)


def bound_udp_ports():
    """Local UDP ports bound on this machine (from /proc/net/udp{,6}; empty where unreadable)."""
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local = line.split()[1]                  # "0100007F:1CE8" = address:port, hex
            ports.add(int(local.rsplit(":", 1)[1], 16))
    return ports


# What rmw_fastrtps accepts as a domain id on Linux (its port mapping); ROS docs: 0..101 is safe.
USER_DOMAIN_IDS = range(0, 233)


def experiment_domain_id(environ=None):
    """``(domain_id, lock, how)`` for an experiment's nodes: the user's ``ROS_DOMAIN_ID`` when set
    (so ``ros2 topic echo`` in the user's shell sees the run; ``lock`` is None), else a free id
    reserved with ``reserve_domain_id``. ``how`` says which, for the one line the CLI prints.
    ValueError (one line) when the variable is not a valid domain id."""
    environ = os.environ if environ is None else environ
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if text:
        try:
            domain_id = int(text)
        except ValueError:
            domain_id = None
        if domain_id not in USER_DOMAIN_IDS:
            raise ValueError(f"ROS_DOMAIN_ID={text!r}: must be an integer in {USER_DOMAIN_IDS.start}.."
                             f"{USER_DOMAIN_IDS.stop - 1} (or unset for a free one)")
        return domain_id, None, "yours, from the environment"
    domain_id, lock = reserve_domain_id()
    return domain_id, lock, "a free one; set ROS_DOMAIN_ID to choose"
