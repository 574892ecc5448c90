"""Node processes for ``experiment``: start an executable, keep its output, stop it cleanly.

Each node's stdout and stderr go to a log file (and a short in-memory tail for error reports)
through a reader thread, which also lets the caller wait for a line (the recorder's
"recording N topics") or follow progress (arm_sim's sim time).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

PACKAGE = "robust_pid_control"


def find_executable(name):
    """Path of this package's executable ``name``: beside this interpreter (pip/venv install),
    else ``lib/robust_pid_control/`` of the ament prefix (colcon install, what ``ros2 run`` uses)."""
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix

        try:
            candidate = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
            if candidate.is_file():
                return str(candidate)
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"executable {name!r} of {PACKAGE} not found (is the package installed "
                                f"and the workspace sourced?)")
    return found


class NodeProcess:
    """One node as a child process with its output captured to ``log_path``."""

    def __init__(self, name, executable, ros_args, env, log_path):
        self.name = name
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self.tail = deque(maxlen=40)
        self._watchers = []
        self._lock = threading.Lock()
        self._log = open(self.log_path, "w", encoding="utf-8")  # closed by the reader thread
        command = [find_executable(executable), "--ros-args", "-r", f"__node:={name}", *ros_args]
        self._log.write("$ " + " ".join(command) + "\n")
        self.process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._read, name=f"{name}-output", daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stdout:
            self._log.write(line)
            self._log.flush()
            text = line.rstrip("\n")
            with self._lock:
                self.tail.append(text)
                for pattern, callback in self._watchers:
                    match = pattern.search(text)
                    if match:
                        callback(match)
        self._log.close()

    def watch(self, pattern, callback):
        """Call ``callback(match)`` for every output line matching ``pattern`` (from now on)."""
        with self._lock:
            self._watchers.append((re.compile(pattern), callback))

    def wait_for_line(self, pattern, timeout_s, alive=None):
        """Block until a line matches (True), the process exits or the timeout passes (False)."""
        seen = threading.Event()
        self.watch(pattern, lambda _match: seen.set())
        if any(re.search(pattern, line) for line in list(self.tail)):
            return True
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if seen.wait(0.05):
                return True
            if self.process.poll() is not None or (alive is not None and not alive()):
                return seen.is_set()
        return False

    @property
    def returncode(self):
        return self.process.poll()

    def stop(self, timeout_s=10.0):
        """SIGINT, then SIGTERM, then SIGKILL, each after ``timeout_s`` / 2; returns the exit code."""
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, timeout_s / 2), (signal.SIGKILL, 5.0)):
            if self.process.poll() is not None:
                break
            self.process.send_signal(sig)
            try:
                self.process.wait(wait_s)
            except subprocess.TimeoutExpired:
                continue
        code = self.process.wait()
        self._reader.join(timeout=2.0)
        return code

    def last_lines(self, count=5):
        with self._lock:
            return list(self.tail)[-count:]
