"""Benchmark ``analyze`` on a synthetic 10-minute 2 kHz bag (state, command, internals: 3.6 M messages).

    .venv/bin/python bench/bench_analyze.py [--minutes 10] [--rate 2000] [--compression none|zstd|lz4]

The bag is synthesized directly as MCAP records with numpy (one fixed-size record block per
control step, chunks of ~768 KiB with Message Index records, like rosbag2's MCAP plugin), holding
the config JSON of each node and a 1 kHz reference covering the whole run; the state is the
reference plus e = A sin(ωt). Prints the time of ``load_run`` + ``summarize_run`` in-process and of
the ``analyze --json`` command, in messages per second; the goal is < 10 s.
"""

import argparse
import json
import math
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

from robust_pid_control import interface
from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.bag import messages
from robust_pid_control.bag.definitions import message_definition
from robust_pid_control.bag.reader import joint_state_layout
from robust_pid_control.core.offline import experiment_parameters
from robust_pid_control.core.reference import CosineReference, SampledTrajectory

NAMES = ["joint1", "joint2"]
LAW = "robust_adaptive_pid_unknown"
LABELS = [f"{kind}/{joint}" for kind in ("e", "de", "ie", "x", "tau") for joint in NAMES] + [
    "p_hat/p1", "p_hat/p2", "p_hat/p3", "b_hat", "epsilon", "lyapunov"]
AMPLITUDE, OMEGA = np.array([0.01, 0.02]), np.array([2.0, 3.0])
CHUNK_BYTES = 786432


def _record(op, body):
    return struct.pack("<BQ", op, len(body)) + body


def _string(text):
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _message(channel, sequence, t_ns, payload):
    return _record(5, struct.pack("<HIQQ", channel, sequence, t_ns, t_ns) + payload)


def _chunk(records, start_ns, end_ns, compression, index):
    """Chunk record + Message Index records ({channel: [(time, offset)]})."""
    if compression == "zstd":
        import zstandard

        data = zstandard.compress(records)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.compress(records)
    else:
        compression, data = "", records
    body = (struct.pack("<QQQI", start_ns, end_ns, len(records), zlib.crc32(records)) + _string(compression)
            + struct.pack("<Q", len(data)) + data)
    out = [_record(6, body)]
    for channel, entries in index.items():
        array = np.asarray(entries, dtype="<u8").tobytes()
        out.append(_record(7, struct.pack("<HI", channel, len(array)) + array))
    return b"".join(out)


def synthesize(path, minutes=10.0, rate_hz=2000.0, compression="none"):
    """Write the synthetic bag as one .mcap file at ``path``; returns its message count."""
    period_ns = round(1e9 / rate_hz)
    steps = round(minutes * 60 * rate_hz)
    duration = steps * period_ns * 1e-9
    parameters = experiment_parameters(LAW, duration_s=duration)
    trajectory = SampledTrajectory.from_reference(CosineReference(), duration, 0.001)
    topics = [interface.CONFIG_TOPIC, interface.TRAJECTORY_TOPIC, interface.JOINT_STATES_TOPIC,
              interface.JOINT_COMMAND_TOPIC, interface.INTERNALS_TOPIC]
    with open(path, "wb") as out:
        out.write(b"\x89MCAP0\r\n" + _record(1, _string("ros2") + _string("bench_analyze")))
        for channel, topic in enumerate(topics, start=1):
            type_name = interface.TOPIC_TYPES[topic]
            out.write(_record(3, struct.pack("<H", channel) + _string(type_name) + _string("ros2msg")
                              + struct.pack("<I", len(message_definition(type_name).encode()))
                              + message_definition(type_name).encode()))
            out.write(_record(4, struct.pack("<HH", channel, channel) + _string(topic) + _string("cdr")
                              + struct.pack("<I", 0)))
        first, index = [], {1: [], 2: []}
        for node, values in parameters.items():
            text = json.dumps({"node": node, "stamp_ns": 0, "parameters": values})
            index[1].append((0, sum(map(len, first))))
            first.append(_message(1, len(index[1]), 0, messages.string_cdr(text)))
        index[2].append((0, sum(map(len, first))))
        first.append(_message(2, 0, 0, messages.joint_trajectory_cdr(
            0, NAMES, trajectory.times_ns.tolist(), trajectory.positions, trajectory.velocities,
            trajectory.accelerations)))
        out.write(_chunk(b"".join(first), 0, 0, compression, index))
        _write_steps(out, steps, period_ns, trajectory, compression)
        out.write(_record(15, struct.pack("<I", 0)) + _record(2, struct.pack("<QQI", 0, 0, 0)) + b"\x89MCAP0\r\n")
    return 3 * steps + len(parameters) + 1


def _write_steps(out, steps, period_ns, trajectory, compression):
    payloads = [messages.joint_state_cdr(0, NAMES, [0.0] * 2, [0.0] * 2, [0.0] * 2),
                messages.joint_state_cdr(0, NAMES, (), (), [0.0] * 2),
                messages.joint_state_cdr(0, LABELS, [0.0] * len(LABELS), frame_id=LAW)]
    layouts = [joint_state_layout(p)[0] for p in payloads]
    records = [_message(channel, 0, 0, p) for channel, p in zip((3, 4, 5), payloads, strict=True)]
    record_offsets = np.cumsum([0] + [len(r) for r in records])[:-1]
    step_bytes = sum(len(r) for r in records)
    per_chunk = max(1, CHUNK_BYTES // step_bytes)
    template = np.frombuffer(b"".join(records), np.uint8)
    for first in range(0, steps, per_chunk):
        k = np.arange(first, min(first + per_chunk, steps))
        t_ns = k.astype(np.int64) * period_ns
        t = t_ns * 1e-9
        q_d, qd_d, _ = trajectory.sample_many_ns(t_ns)
        e = AMPLITUDE * np.sin(OMEGA * t[:, None])
        de = AMPLITUDE * OMEGA * np.cos(OMEGA * t[:, None])
        tau = 10.0 * np.sin(5.0 * t[:, None] + np.array([0.0, 1.0]))
        internals = np.zeros((k.size, len(LABELS)))
        internals[:, 0:2], internals[:, 2:4], internals[:, 8:10] = e, de, tau
        internals[:, 10:13] = [1.0, 0.32, 0.4]
        internals[:, 13], internals[:, 14], internals[:, 15] = t, np.exp(-40 * t), 0.5
        block = np.tile(template, (k.size, 1))
        values = [((q_d + e), (qd_d + de), tau), ((), (), tau), (internals, (), ())]
        for base, layout, fields in zip(record_offsets, layouts, values, strict=True):
            start = base + 31  # record head (9) + message head (22)
            sequence = np.ascontiguousarray(k.astype("<u4")).view(np.uint8).reshape(-1, 4)
            block[:, base + 11:base + 15] = sequence
            stamp = np.ascontiguousarray(t_ns.astype("<u8")).view(np.uint8).reshape(-1, 8)
            block[:, base + 15:base + 23] = stamp
            block[:, base + 23:base + 31] = stamp
            sec_nsec = np.stack([t_ns // 1_000_000_000, t_ns % 1_000_000_000], 1).astype("<u4")
            block[:, start + 4:start + 12] = sec_nsec.view(np.uint8).reshape(-1, 8)
            for (offset, count), array in zip(layout.arrays, fields, strict=True):
                if count:
                    data = np.ascontiguousarray(array, dtype="<f8").view(np.uint8).reshape(k.size, -1)
                    block[:, start + offset:start + offset + 8 * count] = data
        index = {channel: np.stack([t_ns, (k - first).astype(np.int64) * step_bytes + base], 1)
                 for channel, base in zip((3, 4, 5), record_offsets, strict=True)}
        out.write(_chunk(block.tobytes(), int(t_ns[0]), int(t_ns[-1]), compression, index))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=2000.0)
    parser.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none")
    parser.add_argument("--keep", metavar="PATH", help="write the bag here and keep it")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as directory:
        path = Path(args.keep or Path(directory) / "bench.mcap")
        started = time.perf_counter()
        count = synthesize(path, args.minutes, args.rate, args.compression)
        print(f"synthesized {count} messages ({path.stat().st_size / 1e6:.0f} MB, {args.compression}) "
              f"in {time.perf_counter() - started:.1f} s")
        started = time.perf_counter()
        run = load_run(path)
        loaded = time.perf_counter() - started
        summary = summarize_run(run)
        elapsed = time.perf_counter() - started
        print(f"load_run {loaded:.2f} s + summarize_run {elapsed - loaded:.2f} s = {elapsed:.2f} s: "
              f"{count / elapsed / 1e6:.2f} M messages/s ({run.t_ns.size} samples)")
        expected = float(np.sqrt(np.mean(AMPLITUDE**2 / 2)))  # not per joint: a sanity number only
        print(f"rms_error {summary['metrics']['rms_error']} (A/√2 = {(AMPLITUDE / math.sqrt(2)).tolist()}; "
              f"mean {expected:.4g}), warnings: {summary.get('warnings', [])}")
        started = time.perf_counter()
        result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.analyze", str(path), "--json"],
                                capture_output=True, text=True, check=False)
        elapsed = time.perf_counter() - started
        print(f"analyze --json (new process): {elapsed:.2f} s wall, exit {result.returncode}: "
              f"{count / elapsed / 1e6:.2f} M messages/s")
        if result.returncode:
            print(result.stderr)
        print("goal < 10 s:", "met" if elapsed < 10 else "NOT met")


if __name__ == "__main__":
    main()
