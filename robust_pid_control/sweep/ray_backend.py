"""``sweep --ray auto|ADDRESS``: the chunks as Ray tasks of an existing cluster (the runner hands
over the same ``run_chunk`` as its local workers run, so the rows are the same); ray is optional
and imported here only."""

import socket

PROBE_TIMEOUT_S = 10.0

RAY_MISSING = "sweep --ray needs the Python package ray (pip install ray, or pip install 'robust_pid_control[ray]')"


def connect(address):
    """The ray module, connected to the cluster at ``address`` ('auto': the one this machine runs);
    ImportError / ConnectionError with one line saying what is wrong."""
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"{RAY_MISSING} ({error})") from None
    if not ray.is_initialized():
        _probe(address)
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        except Exception as error:      # ray raises ConnectionError, RuntimeError or its own kinds
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise ConnectionError(f"--ray {address}: no Ray cluster answers there ({first}); start one "
                                  "(ray start --head) or give its address") from None
    return ray


def _probe(address):
    """A HOST:PORT address must accept a TCP connection (ray.init would retry for minutes)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S).close()
    except OSError as error:
        raise ConnectionError(f"--ray {address}: no Ray cluster answers there ({error.strerror or error}); "
                              "start one (ray start --head) or give its address") from None


def run_on_ray(run_chunk, store, pending, engine, address, on_done):
    """Run chunk indexes ``pending`` as Ray tasks of ``run_chunk(spec, ids, engine)`` (at most twice
    the cluster's CPUs in flight); ``on_done(index, rows)`` as each finishes."""
    ray = connect(address)
    task = ray.remote(run_chunk)
    limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    queue, running = list(reversed(pending)), {}
    try:
        while queue or running:
            while queue and len(running) < limit:
                index = queue.pop()
                running[task.remote(store.spec, store.chunk_ids(index), engine)] = index
            finished, _ = ray.wait(list(running), num_returns=1)
            for reference in finished:
                on_done(running.pop(reference), ray.get(reference))
    except BaseException:
        for reference in running:
            ray.cancel(reference)
        raise
