"""``sweep --ray``: chunks as tasks of a Ray instance this test starts on 127.0.0.1 (loopback only:
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 makes Ray bind 127.0.0.1) and stops; the rows equal a local
run's. Skipped when ray is not installed (it is optional: ``pip install 'robust_pid_control[ray]'``)."""

import os
import subprocess
import sys

import pytest
import yaml
from test_sweep import SMALL, rows

from robust_pid_control.sweep.runner import run_sweep
from robust_pid_control.sweep.spec import normalize

# Read by ray when it is imported: set before (it only changes which address Ray binds).
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
os.environ.update(LOOPBACK)
ray = pytest.importorskip("ray", reason="ray is not installed (sweep --ray is optional: pip install ray)")


@pytest.fixture(scope="module")
def local_ray():
    """A 2-CPU Ray instance on 127.0.0.1 (its GCS address), shut down after the tests."""
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    try:
        address = ray.get_runtime_context().gcs_address
        assert address.startswith("127.0.0.1:"), f"Ray is not on loopback: {address}"
        yield address
    finally:
        ray.shutdown()


def test_ray_tasks_give_the_rows_of_a_local_run(tmp_path, local_ray):
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump({**SMALL, "chunk_size": 2}))
    result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.sweep", str(spec_path), "--output",
                             str(tmp_path / "ray"), "--ray", local_ray, "--no-report"],
                            capture_output=True, text=True, timeout=600, env={**os.environ, **LOOPBACK})
    assert result.returncode == 0, result.stderr
    run_sweep(normalize(SMALL | {"chunk_size": 2}), tmp_path / "local", workers=1, stream=open(os.devnull, "w"))
    assert rows(tmp_path / "ray") == rows(tmp_path / "local")


def test_an_address_where_no_ray_answers_is_one_line_and_exit_2(tmp_path):
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump(SMALL))
    result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.sweep", str(spec_path), "--output",
                             str(tmp_path / "out"), "--ray", "127.0.0.1:1"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "--ray 127.0.0.1:1: no Ray cluster answers there" in result.stderr
    assert not (tmp_path / "out").exists()
