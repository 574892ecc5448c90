"""``sweep``: the spec's rules, what each factor does to the node parameters, rows for finished and
diverged scenarios, resume after an interruption, and a row reproduced by ``simulate --config``."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from robust_pid_control.core import config
from robust_pid_control.core.envelope import envelope_from
from robust_pid_control.sweep.rows import envelope_breach
from robust_pid_control.sweep.runner import run_sweep
from robust_pid_control.sweep.scenarios import scenario, scenario_parameters
from robust_pid_control.sweep.spec import SpecError, normalize, scenario_count

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"name": "small", "laws": ["robust_adaptive_pid_known", "adaptive_pd_known"], "duration": 0.2,
         "transient": 0.1, "seed": 3, "samples": 2, "chunk_size": 3,
         "factors": {"disturbance_scale": {"values": [1, 4]}, "payload": {"uniform": [0.0, 0.5]}}}


def sweep_cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "robust_pid_control.cli.sweep", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kwargs)


def write_spec(path, document):
    path.write_text(yaml.safe_dump(document))
    return path


def rows(directory):
    """The rows of DIR/results.parquet, NaN as None (so that equal rows compare equal)."""
    table = pq.read_table(Path(directory) / "results.parquet").to_pylist()
    return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()} for row in table]


@pytest.mark.parametrize(("text", "message"), [
    ("/**:\n  ros__parameters:\n    contrl_period: 0.001\n", "sets 'contrl_period', which no node of "
     "robust_pid_control has; did you mean 'control_period'?"),
    ("controller:\n  ros__parameters:\n    kpp: [1.0, 2.0]\n", "controller has no parameter 'kpp'"),
])
def test_a_config_file_with_a_name_no_node_has_fails_the_spec(tmp_path, text, message):
    (tmp_path / "typo.yaml").write_text(text)
    spec = write_spec(tmp_path / "spec.yaml", {**SMALL, "config": ["typo.yaml"]})
    result = sweep_cli(spec, "--output", tmp_path / "out")
    assert result.returncode == 2 and result.stderr.startswith("sweep: error: config: parameter file "), result.stderr
    assert message in result.stderr and result.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("change", "message"), [
    ({"factors": {"disturbance_scal": {"values": [1]}}}, "unknown factor 'disturbance_scal'; valid: disturbance_scale"),
    ({"factors": {"disturbance_scale": {"values": [-1]}}},
     "factor disturbance_scale: value -1 out of range, must be >= 0"),
    ({"factors": {"control_rate_hz": {"values": [0]}}}, "factor control_rate_hz: value 0 out of range, must be > 0"),
    ({"factors": {"nominal_error.m2": {"uniform": [-1.5, 0.5]}}}, "value -1.5 out of range, must be > -1"),
    ({"factors": {"payload": {"uniform": [0.5, 0.1]}}}, "low must be < high"),
    ({"factors": {"payload": {"gauss": [0.5, 0.1]}}}, "one of values, uniform, loguniform, integers, choice"),
    ({"factors": {"disturbance_type": {"values": ["wind"]}}}, "must be one of none, paper, affine"),
    ({"laws": []}, "laws: must be a non-empty list"),
    ({"laws": ["adaptive_pid"]}, "laws: unknown law 'adaptive_pid'"),
    ({"factors": {"payload": {"values": []}}}, "values needs a non-empty list"),
    ({"robot": "kuka"}, "robot = 'kuka': unknown robot; valid: paper_arm, ur5, panda"),
    ({"samples": 3, "factors": {"payload": {"values": [0.1]}}}, "random factors"),
    ({"duraton": 1.0}, "unknown spec key(s) ['duraton']"),
])
def test_a_bad_spec_is_one_line_and_exit_2_before_any_scenario_runs(tmp_path, change, message):
    spec = write_spec(tmp_path / "spec.yaml", {**SMALL, **change})
    result = sweep_cli(spec, "--output", tmp_path / "out")
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("sweep: error: "), result.stderr
    assert message in result.stderr
    assert not (tmp_path / "out").exists()


def test_the_design_is_the_grid_times_the_samples_times_the_laws_with_paired_random_draws():
    spec = normalize(SMALL)
    assert scenario_count(spec) == 2 * 2 * 2
    items = [scenario(spec, i) for i in range(8)]
    assert [item.law for item in items] == ["robust_adaptive_pid_known"] * 4 + ["adaptive_pd_known"] * 4
    assert [item.factors["disturbance_scale"] for item in items[:4]] == [1, 1, 4, 4]
    # Case c has the same draws under every law, from default_rng([seed, c]) alone.
    for c in range(4):
        assert items[c].factors == items[c + 4].factors
        assert items[c].factors["payload"] == np.random.default_rng([3, c]).uniform(0.0, 0.5)
    assert len({item.factors["payload"] for item in items[:4]}) == 4


def test_factors_set_the_node_parameters_they_name():
    spec = normalize({**SMALL, "samples": 1, "factors": {}})
    factors = {"disturbance_scale": 3.0, "nominal_error.r1": -0.25, "payload": 0.2, "gain_scale": 0.5,
               "initial_position_offset.joint2": 0.1, "position_noise_sigma": 1e-4, "control_rate_hz": 5000.0,
               "disturbance_type": "sinusoidal"}
    item = scenario(spec, 0).__class__(7, 7, "adaptive_pd_known", factors)
    p = scenario_parameters(spec, item)
    arm, controller = p["arm_sim"], p["controller"]
    assert arm["disturbance.constant"] == [3.0, 3.0] and arm["disturbance.error_gain"] == 6.0
    assert arm["disturbance.velocity_error_gain"] == 15.0 and arm["disturbance.amplitude"] == [3.0, 3.0]
    assert arm["disturbance.type"] == "sinusoidal"
    assert controller["nominal.r1"] == 0.75 and arm["plant.r1"] == 1.0
    assert arm["plant.m2"] == pytest.approx(0.7) and controller["nominal.m2"] == 0.5   # payload unmodelled
    assert controller["kp"] == [500.0, 200.0] and controller["kd"] == [90.0, 75.0]
    assert arm["initial_position"] == [0.6, pytest.approx(0.4)]
    assert arm["sensor_noise.position_sigma"] == 1e-4 and arm["sensor_noise.seed"] == 7
    assert arm["control_period"] == controller["control_period"] == 0.0002
    assert controller["law"] == "adaptive_pd_known" and arm["duration"] == 0.2
    config.arm_setup(arm)       # all valid node parameters


def test_rows_resume_and_a_changed_spec_is_refused(tmp_path):
    spec = normalize(SMALL)
    out = tmp_path / "run"
    run_sweep(spec, out, workers=1, stream=open(os.devnull, "w"))
    first = rows(out)
    assert [r["scenario_id"] for r in first] == list(range(8))
    assert all(not r["diverged"] and r["rms_error/joint1"] > 0 for r in first)
    assert {"scenario_id", "law", "duration_s", "control_rate_hz", "diverged", "divergence_time_s",
            "rms_error_after_transient/joint1", "torque_variation_per_s/joint2", "payload"} <= set(first[0])
    # A lost chunk (a run killed in it) is recomputed; the finished ones are kept as they are.
    parts = sorted((out / "parts").glob("*.parquet"))
    assert len(parts) == 3
    kept = parts[0].stat().st_mtime_ns
    parts[1].unlink()
    (out / "results.parquet").unlink()
    run_sweep(spec, out, workers=1, stream=open(os.devnull, "w"))
    assert rows(out) == first and parts[0].stat().st_mtime_ns == kept
    changed = normalize({**SMALL, "seed": 4})
    with pytest.raises(SpecError, match="the spec changed since that run"):
        run_sweep(changed, out, workers=1)


def test_diverging_scenarios_are_rows_with_their_divergence_time(tmp_path):
    """At 1 kHz the paper's gains are unstable (NOTES.md): with the default effort limit the torque
    pins at ±2000 N·m and the safety envelope breaks; without a limit the state blows up."""
    unlimited = tmp_path / "unlimited.yaml"
    unlimited.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"effort_limit": [1e12, 1e12]}}}))
    base = {**SMALL, "laws": ["adaptive_pd_known"], "duration": 1.0, "samples": 1,
            "factors": {"control_rate_hz": {"values": [1000, 2000]}}}
    run_sweep(normalize(base), tmp_path / "run", workers=1, stream=open(os.devnull, "w"))
    slow, fast = rows(tmp_path / "run")
    assert slow["diverged"] and 0 < slow["divergence_time_s"] < 1.0 and "safety envelope" in slow["failure"]
    assert slow["max_torque/joint1"] == 2000.0        # the offline run went on: its metrics are kept
    assert not fast["diverged"] and fast["divergence_time_s"] is None and fast["rms_error/joint1"] > 0
    run_sweep(normalize({**base, "config": [str(unlimited)]}), tmp_path / "blown", workers=1,
              stream=open(os.devnull, "w"))
    slow, fast = rows(tmp_path / "blown")
    assert slow["diverged"] and 0 < slow["divergence_time_s"] < 1.0 and "diverged at t" in slow["failure"]
    assert slow["rms_error/joint1"] is None and not fast["diverged"]


def test_the_envelope_on_a_whole_log_agrees_with_the_nodes_check_state_by_state():
    rng = np.random.default_rng(5)
    period_ns, steps = 500_000, 400
    for trial in range(40):
        q_d = rng.normal(size=(steps, 2))
        q = q_d + rng.normal(scale=0.3, size=(steps, 2)) * (rng.random((steps, 1)) < 0.99)
        qd = rng.normal(scale=8.0, size=(steps, 2))
        tau = np.where(rng.random((steps, 2)) < 0.05 * (trial % 4), 2000.0, rng.normal(size=(steps, 2)))
        if trial % 3 == 0:      # a NaN state breaks the envelope; a NaN torque is not pinned
            q[rng.integers(1, steps), rng.integers(2)] = np.nan
            tau[rng.integers(steps), 0] = np.nan
        if trial % 2:           # a scenario's columns of a batch's (N, B, n) records: strided
            q, qd = (np.stack([np.zeros_like(a), a], axis=1)[:, 1] for a in (q, qd))
        limits = [(3.0 * rng.random(), 30.0 * rng.random() + 20, 0.02 * rng.random())[i] * (trial % 5 != i)
                  for i in range(3)]
        if trial % 8 == 7:      # pinned for exactly the allowed time, then one period more
            limits = [0.0, 0.0, 10 * period_ns * 1e-9]
            tau[:] = 0.0
            tau[20:30, 0] = tau[50:61, 1] = 2000.0
        envelope = envelope_from(*limits, (2000.0, 2000.0), ("joint1", "joint2"))
        expected = None
        for k in range(1, steps):
            if envelope.check(k * period_ns, period_ns, q[k].tolist(), qd[k].tolist(), tau[k - 1].tolist(),
                              q_d[k].tolist()):
                expected = k * period_ns * 1e-9
                break
        breach = envelope_breach(envelope_from(*limits, (2000.0, 2000.0), ("joint1", "joint2")), period_ns,
                                 q, qd, q_d, tau)
        assert (None if breach is None else breach[0]) == expected, trial


@pytest.fixture(scope="module")
def noisy_sweep(tmp_path_factory):
    """The output directory of a small sweep with a random nominal r1 and sensor noise (2 workers)."""
    directory = tmp_path_factory.mktemp("noisy_sweep")
    spec_path = write_spec(directory / "spec.yaml", {**SMALL, "factors": {
        **SMALL["factors"], "nominal_error.r1": {"uniform": [-0.2, 0.2]}, "position_noise_sigma": {"values": [1e-4]}}})
    out = directory / "run"
    result = sweep_cli(spec_path, "--output", out, "--workers", "2")
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.parametrize("law_index", [0, 1])
def test_simulate_config_of_a_printed_scenario_reproduces_its_row(tmp_path, noisy_sweep, law_index):
    out = noisy_sweep
    row = rows(out)[4 * law_index + 3]
    printed = sweep_cli("--scenario", row["scenario_id"], out)
    assert printed.returncode == 0, printed.stderr
    (tmp_path / "scenario.yaml").write_text(printed.stdout)
    simulated = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", "--config",
                                tmp_path / "scenario.yaml", "--transient", str(row["transient_s"]), "--json"],
                               capture_output=True, text=True, timeout=120)
    assert simulated.returncode == 0, simulated.stderr
    summary = json.loads(simulated.stdout)
    assert summary["law"] == row["law"]
    for metric, values in summary["metrics"].items():
        if metric in ("parameter_true", "parameter_estimate_final"):
            continue
        for joint, value in zip(summary["joints"], values, strict=True):
            assert value == pytest.approx(row[f"{metric}/{joint}"], rel=1e-9, abs=0)
    assert (out / "report.md").exists() and (out / "figures" / "payload.png").exists()


def _as_in_a_terminal():
    """preexec_fn: SIGINT at its default, as for a terminal's foreground job (a background job
    of a non-interactive shell, e.g. a CI runner's, inherits it ignored; so does Python then)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_saves_finished_chunks_and_the_same_command_resumes(tmp_path, stop):
    # 64 one-scenario chunks of 4000 steps (~0.08 s each on a fast machine, ~2.5 s in all): the
    # signal, within 0.02 s of the first saved chunk, lands mid-sweep on any machine.
    chunks = 64
    spec_path = write_spec(tmp_path / "spec.yaml", {**SMALL, "chunk_size": 1, "duration": 2.0, "samples": chunks // 4})
    out = tmp_path / "run"
    command = [sys.executable, "-m", "robust_pid_control.cli.sweep", str(spec_path), "--output", str(out),
               "--workers", "2", "--no-report"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=_as_in_a_terminal)
    try:
        deadline = time.monotonic() + 600
        while not list((out / "parts").glob("*.parquet")) and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        process.send_signal(stop)
        _, stderr = process.communicate(timeout=300)
    finally:
        process.kill()
    assert process.returncode == 130, f"status {process.returncode}, not stopped by the signal:\n{stderr}"
    assert stderr.strip().splitlines()[-1].startswith("sweep: error: interrupted: "), stderr
    assert "run the same command again to resume" in stderr and "Traceback" not in stderr, stderr
    saved = len(list((out / "parts").glob("*.parquet")))
    assert 1 <= saved < chunks and not (out / "results.parquet").exists()
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming: {saved} of {chunks} chunks already done" in resumed.stderr
    # The rows do not depend on the chunking: the reference is one chunk (fast).
    reference = tmp_path / "reference"
    run_sweep(normalize({**yaml.safe_load(spec_path.read_text()), "chunk_size": chunks}), reference, workers=1,
              stream=open(os.devnull, "w"))
    assert rows(out) == rows(reference)


def test_without_pyarrow_the_sweep_refuses_in_one_line_before_running(tmp_path):
    shim = tmp_path / "shim" / "pyarrow"
    shim.mkdir(parents=True)
    (shim / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'pyarrow'\", name='pyarrow')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(shim.parent), os.environ.get("PYTHONPATH")]))}
    result = sweep_cli(write_spec(tmp_path / "spec.yaml", SMALL), "--output", tmp_path / "out", env=env)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "the Python package pyarrow is needed (pip install pyarrow" in result.stderr
    assert not (tmp_path / "out").exists()


def test_the_batched_engine_gives_the_rows_of_simulates_own_code(tmp_path):
    """Every column, to the bit, for all six laws, with sensor noise, a random nominal error, a
    rate at which the loop breaks the safety envelope and two transients in one batch (its metrics
    are reduced over the scenario axis, one reduction per transient)."""
    document = {**SMALL, "laws": list(config.LAWS), "duration": 0.6, "samples": 2, "chunk_size": 16,
                "factors": {"control_rate_hz": {"values": [1000, 2000]}, "nominal_error.r1": {"uniform": [-0.2, 0.2]},
                            "velocity_noise_sigma": {"values": [0.0, 0.01]}, "transient": {"values": [0.2, 0.4]}}}
    spec = normalize(document)
    for engine in ("single", "batched"):
        run_sweep(spec, tmp_path / engine, workers=1, engine=engine, stream=open(os.devnull, "w"))
    single, batched = rows(tmp_path / "single"), rows(tmp_path / "batched")
    assert single == batched
    assert any(r["diverged"] for r in single) and not all(r["diverged"] for r in single)


def test_auto_batches_every_group_with_a_batched_form_even_of_one_scenario(monkeypatch):
    # A batch of one costs less than a single run (bench_sweep.py --crossover), and the rows are
    # the same either way (the test above). A chunk's groups: one per law here.
    from collections import Counter

    from robust_pid_control.sweep import batched, runner

    batch_sizes, real = [], batched._run_group

    def counted(spec, members, period_ns, steps):
        batch_sizes.append(len(members))
        return real(spec, members, period_ns, steps)

    monkeypatch.setattr(batched, "_run_group", counted)
    spec = normalize({**SMALL, "samples": 12, "chunk_size": 64})
    laws = Counter(scenario(spec, i).law for i in range(spec["samples"] * 2 * len(SMALL["laws"])))
    assert min(laws.values()) > 9    # ids 0 .. 9: one law, one group
    same = lambda v: None if isinstance(v, float) and math.isnan(v) else v   # noqa: E731
    for size in (1, 2, 9):
        batch_sizes.clear()
        auto = runner.run_chunk(spec, range(size))
        assert batch_sizes == [size], size            # one batch of the group, whatever its size
        single = runner.run_chunk(spec, range(size), engine="single")
        assert {k: [same(v) for v in values] for k, values in auto.items()} == \
            {k: [same(v) for v in values] for k, values in single.items()}


def test_a_ros2_control_configuration_is_swept_with_its_command_delay_by_simulates_code(tmp_path):
    # command_type float64_multi_array: one period of delay (the batched form has none, so auto
    # runs such chunks one by one and an explicit batched engine refuses).
    from robust_pid_control.sweep import runner
    from robust_pid_control.sweep.rows import run_single

    params = tmp_path / "ros2_control.yaml"
    params.write_text("/**/controller:\n  ros__parameters:\n    command_type: float64_multi_array\n")
    spec = normalize({**SMALL, "laws": ["adaptive_pd_known"], "samples": 8, "chunk_size": 16, "config": [str(params)]})
    got = runner.run_chunk(spec, range(10))
    expected = [run_single(spec, scenario(spec, i)) for i in range(10)]
    assert got["rms_error/joint1"] == [row["rms_error/joint1"] for row in expected]
    undelayed = runner.run_chunk(normalize({**SMALL, "laws": ["adaptive_pd_known"], "samples": 4}), range(1))
    assert got["rms_error/joint1"][0] != undelayed["rms_error/joint1"][0]
    with pytest.raises(ValueError, match="no batched form; use --engine single"):
        runner.run_chunk(spec, range(2), engine="batched")


def test_the_report_of_a_text_factor_names_its_levels(tmp_path):
    # disturbance_type's levels are words: the tables print them (a number format crashed).
    from robust_pid_control.sweep.output import write_report

    spec = normalize({**SMALL, "samples": 1, "factors": {"disturbance_type": {"values": ["none", "random"]}}})
    run_sweep(spec, tmp_path, workers=1, stream=open(os.devnull, "w"))
    written = write_report(tmp_path / "results.parquet", tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert "| disturbance_type | none |" in report and "| disturbance_type | random |" in report
    assert tmp_path / "figures" / "disturbance_type.png" in written


@pytest.mark.parametrize("name, scenarios", [("quick", 200), ("paper_robustness", 240), ("random_disturbance", 180)])
def test_the_shipped_specs_load_with_their_documented_size(name, scenarios):
    from robust_pid_control.sweep.spec import load_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "config" / "sweeps" / f"{name}.yaml")
    assert scenario_count(spec) == scenarios
