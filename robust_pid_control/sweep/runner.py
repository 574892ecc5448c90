"""Running a sweep: chunks of scenarios on local worker processes (or Ray tasks, ray_backend.py),
each finished chunk saved at once, a progress line with ETA on stderr.

A chunk is computed by ``run_chunk`` wherever it runs: batched (batched.py) when the robot has a
batched model, else scenario by scenario with ``simulate``'s own code.
"""

import multiprocessing
import os
import signal
import sys
import time

from robust_pid_control.sweep.batched import run_batched
from robust_pid_control.sweep.ray_backend import run_on_ray
from robust_pid_control.sweep.robots import robot_from
from robust_pid_control.sweep.rows import columns, run_single
from robust_pid_control.sweep.scenarios import scenario
from robust_pid_control.sweep.store import SweepStore

ENGINES = ("auto", "single", "batched")


def run_chunk(spec, ids, engine="auto"):
    """{column: list} of the rows of scenarios ``ids`` (a range), in id order: batched (every
    group that can share a batch; auto, when the robot has a batched model: what
    ``run_batched(auto=True)`` batches), or one by one by ``simulate``'s code (single)."""
    items = [scenario(spec, i) for i in ids]
    if engine == "batched" or (engine == "auto" and robot_from(spec["robot"]).batched):
        rows = run_batched(spec, items, auto=engine == "auto")
    else:
        rows = {item.scenario_id: run_single(spec, item) for item in items}
    names = [name for name, _ in columns(spec)]
    ordered = [rows[i] for i in ids]
    return {name: [row[name] for row in ordered] for name in names}


class Progress:
    """``sweep: 120/400 scenarios (30 %), 41.2/s, ETA 0:00:07`` on one refreshed stderr line."""

    def __init__(self, total, done, stream=sys.stderr, interval_s=0.5):
        self.total, self.done, self.start_done = total, done, done
        self.stream, self.interval_s = stream, interval_s
        self.started = self.last = time.monotonic()
        self.tty = getattr(stream, "isatty", lambda: False)()

    def advance(self, count):
        self.done += count
        now = time.monotonic()
        if now - self.last >= self.interval_s or self.done == self.total:
            self.last = now
            self.show(now)

    def show(self, now=None):
        elapsed = (now or time.monotonic()) - self.started
        rate = (self.done - self.start_done) / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = time.strftime("%H:%M:%S", time.gmtime(left)) if left == left else "?"
        text = (f"sweep: {self.done}/{self.total} scenarios ({100 * self.done / self.total:.0f} %), "
                f"{rate:.1f}/s, ETA {eta}")
        self.stream.write(("\r" + text) if self.tty else text + "\n")
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _worker_signals():
    """Workers leave SIGINT to the parent, which cancels and saves what has finished; SIGTERM
    (the parent's ``pool.terminate``) ends them, whatever handler the parent had when it forked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _chunk_task(arguments):
    index, spec, ids, engine = arguments
    return index, run_chunk(spec, ids, engine)


def _local(store, pending, engine, workers, on_done):
    """Run chunk indexes ``pending`` on ``workers`` processes (in this process for 1); results
    arrive chunk by chunk (a chunk's rows are the only ones in memory). On an interrupt the
    workers are terminated at once: their running chunks are lost, the saved ones stay."""
    spec = store.spec
    if workers == 1:
        for index in pending:
            on_done(index, run_chunk(spec, store.chunk_ids(index), engine))
        return
    pool = multiprocessing.Pool(workers, initializer=_worker_signals)
    try:
        tasks = ((index, spec, store.chunk_ids(index), engine) for index in pending)
        for index, rows in pool.imap_unordered(_chunk_task, tasks):
            on_done(index, rows)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def run_sweep(spec, output, workers=None, engine="auto", ray_address=None, stream=sys.stderr):
    """Run (or resume) the sweep into ``output``; returns the ``SweepStore`` once results.parquet exists."""
    store = SweepStore(output, spec).open()
    done = store.done()
    pending = [i for i in range(store.chunks) if i not in done]
    progress = Progress(store.scenarios, sum(len(store.chunk_ids(i)) for i in done), stream)
    if done and pending:
        stream.write(f"sweep: resuming: {len(done)} of {store.chunks} chunks already done\n")

    def on_done(index, rows):
        store.write_part(index, rows)
        progress.advance(len(store.chunk_ids(index)))

    try:
        if ray_address is not None:
            run_on_ray(run_chunk, store, pending, engine, ray_address, on_done)
        else:
            _local(store, pending, engine, workers or os.cpu_count() or 1, on_done)
    finally:
        progress.close()
    store.merge()
    return store
