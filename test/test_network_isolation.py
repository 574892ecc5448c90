"""Issue 4, "All nodes": with no discovery variable set, nothing the nodes send leaves loopback.

The whole loop (arm_sim, trajectory, controller, recorder — the real console scripts) runs
inside a network namespace whose only way off loopback is a veth pair this test owns::

    namespace rpc_iso_<pid>_<k>:  lo 127.0.0.1 (up), <inner> 10.2xx.n.2/24, default via 10.2xx.n.1
    root namespace:               <outer> 10.2xx.n.1/24   (subnet picked from the pid)

IPv6 is off on both ends, so bringing the link up sends no router solicitation or neighbour
discovery: every frame on the veth is one a process in the namespace chose to send off
loopback. The inner end's ``tx_packets`` counter says how many; an AF_PACKET capture on the
outer end says what they were.

A user who picks a discovery range or static peers gets what they picked — on the wire too,
which is also the positive control: the same loop with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
does put Fast DDS discovery on the veth, so the zero of the default run is a measurement, not
a blind spot.

Needs root (CAP_NET_ADMIN + CAP_SYS_ADMIN) and iproute2's ``ip netns``; skipped with the reason
otherwise (CI runs as root).
"""

import itertools
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from node_helpers import HANG_GUARD_S

from robust_pid_control.ros_env import DISCOVERY_VARIABLES

BIN = Path(sys.executable).parent
SIM_DURATION_S = 1.0  # lockstep at 2 kHz: 2000 state/command round trips before arm_sim exits 0
LOOP_TIMEOUT_S = HANG_GUARD_S   # deadlines guard against hangs only (a loaded machine is slow)
STOP_TIMEOUT_S = 30.0           # the nodes wait up to 10 s for their last samples' acknowledgements
# Fast DDS's default port mapping: SPDP multicast discovery of domain d on 239.255.0.1:7400 + 250 d.
DISCOVERY_MULTICAST_GROUP = "239.255.0.1"


def discovery_multicast_port(domain_id):
    return 7400 + 250 * domain_id


# --- The namespace, its veth pair and a capture of the veth -----------------------------------

_ETH_P_ALL = 0x0003
_ETHERTYPE_IPV4 = 0x0800
_ETHERTYPE_ARP = 0x0806
_IPPROTO_UDP = 17
_RTPS_MAGIC = b"RTPS"
_sequence = itertools.count()


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=check)


def unavailable_reason():
    """Why this machine cannot run the namespace tests, or None when it can."""
    if os.geteuid() != 0:
        return "network-namespace isolation test needs root (ip netns add / veth)"
    if shutil.which("ip") is None:
        return "network-namespace isolation test needs iproute2's `ip`"
    remove_stale_namespaces()
    probe = f"rpc_iso_probe_{os.getpid()}"
    created = _ip("netns", "add", probe, check=False)
    if created.returncode != 0:
        return f"`ip netns add` is not permitted here: {created.stderr.strip()}"
    _ip("netns", "delete", probe, check=False)
    return None


def remove_stale_namespaces():
    """Delete namespaces left by a test process that was killed before it could clean up."""
    listed = _ip("netns", "list", check=False).stdout.split()
    for name in listed:
        parts = name.split("_")
        if name.startswith("rpc_iso_") and len(parts) == 4 and parts[2].isdigit():
            if not Path(f"/proc/{parts[2]}").exists():
                _ip("netns", "delete", name, check=False)


@dataclass(frozen=True)
class Frame:
    """One Ethernet frame seen on the veth, decoded as far as the tests need."""

    ethertype: int
    protocol: int | None = None  # IPv4 protocol number
    source: str = ""
    destination: str = ""
    source_port: int | None = None
    destination_port: int | None = None
    payload: bytes = b""

    @property
    def is_rtps(self):
        """A DDS (RTPS) datagram: UDP whose payload starts with the RTPS magic."""
        return self.protocol == _IPPROTO_UDP and self.payload.startswith(_RTPS_MAGIC)

    @classmethod
    def parse(cls, data):
        (ethertype,) = struct.unpack_from("!H", data, 12)
        if ethertype != _ETHERTYPE_IPV4 or len(data) < 34:
            return cls(ethertype)
        header_length = (data[14] & 0x0F) * 4
        protocol = data[23]
        source, destination = (socket.inet_ntoa(data[offset:offset + 4]) for offset in (26, 30))
        if protocol != _IPPROTO_UDP:
            return cls(ethertype, protocol, source, destination)
        udp = 14 + header_length
        source_port, destination_port = struct.unpack_from("!HH", data, udp)
        return cls(ethertype, protocol, source, destination, source_port, destination_port, data[udp + 8:])

    def __str__(self):
        if self.ethertype == _ETHERTYPE_ARP:
            return "ARP"
        if self.ethertype != _ETHERTYPE_IPV4:
            return f"ethertype 0x{self.ethertype:04x}"
        if self.protocol != _IPPROTO_UDP:
            return f"IPv4 proto {self.protocol} {self.source} -> {self.destination}"
        kind = "RTPS" if self.is_rtps else "UDP"
        return f"{kind} {self.source}:{self.source_port} -> {self.destination}:{self.destination_port}"


class FrameCapture:
    """Every frame the namespace sends into the veth, read on the outer end (root namespace)."""

    def __init__(self, interface):
        self._socket = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self._socket.bind((interface, 0))
        self._socket.setblocking(False)
        self._frames = []

    def frames(self):
        """Frames received so far from the namespace (those the root namespace sent are left out)."""
        while True:
            try:
                data, address = self._socket.recvfrom(65535)
            except BlockingIOError:
                return list(self._frames)
            if address[2] != socket.PACKET_OUTGOING:
                self._frames.append(Frame.parse(data))

    def close(self):
        self._socket.close()


class IsolatedNetwork:
    """Context manager: creates the namespace and veth pair, deletes both on exit (always)."""

    def __init__(self):
        pid, k = os.getpid(), next(_sequence)
        self.name = f"rpc_iso_{pid}_{k}"
        self.inner, self.outer = f"rpi{pid}_{k}", f"rpo{pid}_{k}"  # <= 15 characters (IFNAMSIZ)
        subnet = f"10.{200 + (pid >> 8) % 50}.{pid % 256}"
        self.inner_address, self.outer_address = f"{subnet}.2", f"{subnet}.1"
        self._captures = []

    def __enter__(self):
        try:
            self._create()
        except BaseException:
            self._delete()
            raise
        return self

    def __exit__(self, *_exc):
        self._delete()

    def _create(self):
        _ip("netns", "add", self.name)
        _ip("link", "add", self.outer, "type", "veth", "peer", "name", self.inner)
        _ip("link", "set", self.inner, "netns", self.name)
        self._disable_ipv6(None, self.outer)
        self._disable_ipv6(self.name, self.inner)
        _ip("addr", "add", f"{self.outer_address}/24", "dev", self.outer)
        _ip("link", "set", self.outer, "up")
        _ip("-n", self.name, "addr", "add", f"{self.inner_address}/24", "dev", self.inner)
        _ip("-n", self.name, "link", "set", self.inner, "up")
        _ip("-n", self.name, "link", "set", "lo", "up")
        _ip("-n", self.name, "route", "add", "default", "via", self.outer_address)

    @staticmethod
    def _disable_ipv6(namespace, interface):
        command = ["sysctl", "-qw", f"net.ipv6.conf.{interface}.disable_ipv6=1"]
        if namespace is not None:
            command = ["ip", "netns", "exec", namespace, *command]
        subprocess.run(command, capture_output=True, timeout=10)  # no IPv6 at all: nothing to silence

    def _delete(self):
        for capture in self._captures:
            capture.close()
        _ip("netns", "delete", self.name, check=False)  # takes the inner end, and so the pair, with it
        _ip("link", "delete", self.outer, check=False)

    def command(self, argv):
        """``argv`` run inside the namespace (``ip netns exec`` execs it: same pid, same signals)."""
        return ["ip", "netns", "exec", self.name, *map(str, argv)]

    def sent_packets(self):
        """Packets the namespace has transmitted into the veth so far (the inner end's counter)."""
        shown = _ip("-n", self.name, "-j", "-s", "link", "show", "dev", self.inner)
        return json.loads(shown.stdout)[0]["stats64"]["tx"]["packets"]

    def capture(self):
        """Start capturing now; closed with the network."""
        self._captures.append(FrameCapture(self.outer))
        return self._captures[-1]


# --- The loop inside the namespace ---------------------------------------------------------

@pytest.fixture(scope="module")
def network_namespaces():
    reason = unavailable_reason()
    if reason is not None:
        pytest.skip(reason)


@pytest.fixture
def network(network_namespaces):
    """A fresh namespace + veth pair, deleted after the test whatever happened."""
    with IsolatedNetwork() as isolated:
        yield isolated


def user_environment(**chosen):
    """The environment of a user who set no ROS discovery variable, plus the ones in ``chosen``.

    ``ROS_DOMAIN_ID`` is the test's own (``ros_domain``); AMENT_PREFIX_PATH points at this
    interpreter's prefix (the venv with the ROS wheels and this package's ament index).
    """
    environ = {name: value for name, value in os.environ.items() if name not in DISCOVERY_VARIABLES}
    environ["AMENT_PREFIX_PATH"] = sys.prefix
    environ.update(chosen)
    return environ


@dataclass
class LoopRun:
    exit_codes: dict
    logs: dict

    def failure_report(self):
        return "\n".join(f"--- {name} (exit {self.exit_codes[name]}):\n{self.logs[name]}" for name in self.logs)


def _loop_commands(output_directory):
    sim_time = ["-p", "use_sim_time:=true"]
    return {
        "recorder": ["recorder", "--ros-args", *sim_time, "-p", f"output_directory:={output_directory}",
                     "-p", "bag_name:=isolation"],
        "trajectory": ["trajectory", "--ros-args", *sim_time, "-p", f"duration:={SIM_DURATION_S}"],
        "controller": ["controller", "--ros-args", *sim_time, "-p", "min_command_subscribers:=2"],
        "arm_sim": ["arm_sim", "--ros-args", "-p", "mode:=lockstep", "-p", f"duration:={SIM_DURATION_S}",
                    "-p", "min_subscribers:=2"],
    }


def run_loop(network, environ, workdir):
    """Run the lockstep loop inside ``network`` until arm_sim ends, then SIGINT the others."""
    processes, log_files = {}, {}
    try:
        for name, (executable, *args) in _loop_commands(workdir).items():
            log_files[name] = open(workdir / f"{name}.log", "w+")
            processes[name] = subprocess.Popen(network.command([BIN / executable, *args]), env=environ,
                                               cwd=workdir, stdout=log_files[name], stderr=subprocess.STDOUT)
        try:
            processes["arm_sim"].wait(timeout=LOOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pass  # reported below as arm_sim's missing exit status
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for process in processes.values():
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()
        logs = {}
        for name, handle in log_files.items():
            handle.seek(0)
            logs[name] = handle.read()
            handle.close()
    time.sleep(0.1)  # let the last frames reach the capture socket
    return LoopRun({name: process.returncode for name, process in processes.items()}, logs)


def assert_loop_ran(run):
    """Every node exited 0, and arm_sim on its own after the whole run (a SIGINT also gives 0)."""
    assert run.exit_codes == dict.fromkeys(run.exit_codes, 0), run.failure_report()
    assert "finished: sim time" in run.logs["arm_sim"], run.failure_report()


def describe(frames):
    return f"{len(frames)} frame(s) left the namespace: " + "; ".join(sorted({str(frame) for frame in frames}))


def test_the_loop_with_default_discovery_sends_no_packet_off_loopback(network, ros_domain, tmp_path):
    capture = network.capture()
    run = run_loop(network, user_environment(), tmp_path)
    frames = capture.frames()
    assert_loop_ran(run)
    assert network.sent_packets() == 0, describe(frames)
    assert frames == [], describe(frames)


def test_a_user_chosen_subnet_range_puts_dds_discovery_on_the_veth(network, ros_domain, tmp_path):
    # The positive control: the same loop, the same namespace set-up, one variable changed.
    capture = network.capture()
    run = run_loop(network, user_environment(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"), tmp_path)
    frames = capture.frames()
    assert_loop_ran(run)
    assert network.sent_packets() > 0
    discovery = [frame for frame in frames if frame.is_rtps and frame.destination == DISCOVERY_MULTICAST_GROUP
                 and frame.destination_port == discovery_multicast_port(ros_domain)]
    assert discovery, describe(frames)


@pytest.mark.parametrize("user_range", [None, "LOCALHOST"], ids=["peers-only", "peers-and-localhost-range"])
def test_user_set_static_peers_are_contacted_through_the_veth(network, ros_domain, tmp_path, user_range):
    chosen = {"ROS_STATIC_PEERS": network.outer_address}
    if user_range is not None:
        chosen["ROS_AUTOMATIC_DISCOVERY_RANGE"] = user_range
    capture = network.capture()
    node = subprocess.Popen(network.command([BIN / "trajectory"]), env=user_environment(**chosen),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + HANG_GUARD_S    # until the node (slow to start under load) sends
        while time.monotonic() < deadline and not any(frame.is_rtps for frame in capture.frames()):
            time.sleep(0.1)
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
    frames = capture.frames()
    assert any(frame.is_rtps and frame.destination == network.outer_address for frame in frames), describe(frames)


# --- Inside a real node process: the discovery environment rcl reads at rclpy.init. ---------

PROBE_NODE = '''\
"""A node started through run_node that prints the discovery variables as the C library sees them."""
import ctypes
import sys

from robust_pid_control.nodes.runtime import run_node

getenv = ctypes.CDLL(None).getenv  # what rcl/rmw read (rcutils_get_env), not Python's copy
getenv.restype = ctypes.c_char_p


def probe():
    from rclpy.node import Node

    node = Node("discovery_probe")
    for name in sys.argv[1:]:
        value = getenv(name.encode())
        print(f"{name}={value.decode() if value is not None else '<unset>'}", flush=True)
    node.finished = True
    return node


sys.exit(run_node("discovery_probe", probe, args=[sys.argv[0]]))
'''


def discovery_seen_by_a_node(tmp_path, environ):
    script = tmp_path / "discovery_probe.py"
    script.write_text(PROBE_NODE)
    result = subprocess.run([sys.executable, script, *DISCOVERY_VARIABLES], env=environ, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return dict(line.split("=", 1) for line in result.stdout.splitlines() if "=" in line)


def test_a_node_started_with_no_discovery_variable_runs_on_localhost(tmp_path, ros_domain):
    expected = {**dict.fromkeys(DISCOVERY_VARIABLES, "<unset>"), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert discovery_seen_by_a_node(tmp_path, user_environment()) == expected


# Values a user may choose that keep this test's own traffic on the machine (SUBNET on the wire:
# the positive control above, inside the namespace). rmw resolves static peers when the node is
# created, so they must be resolvable: loopback addresses.
@pytest.mark.parametrize("chosen", [
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"},
    {"ROS_STATIC_PEERS": "127.0.0.2;127.0.0.3"},
    {"ROS_LOCALHOST_ONLY": "1"},
], ids=["range", "static-peers", "legacy-localhost-only"])
def test_a_node_keeps_the_discovery_the_user_chose(tmp_path, ros_domain, chosen):
    expected = {**dict.fromkeys(DISCOVERY_VARIABLES, "<unset>"), **chosen}
    assert discovery_seen_by_a_node(tmp_path, user_environment(**chosen)) == expected
