"""The controller's ``adaptation`` (issue 24): projected and bregman keep every link's P̂ a real body
on every step of the UR5 and Panda runs (read back from the bag with rosbags, checked with
Pinocchio), the Lyapunov value with the Bregman term falls on every step for the known-bound
laws, and bad settings are refused with one line naming the parameter."""

import subprocess
import sys

import numpy as np
import pytest
from test_urdf_loop import _robot_loop

from robust_pid_control.core import config, consistency
from robust_pid_control.core.laws import GainError, make_law
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.core.robots import load_arm

pin = pytest.importorskip("pinocchio")
pytestmark = pytest.mark.core


def _run(robot, law, adaptation, duration_s=1.0, **controller):
    parameters = experiment_parameters(law, duration_s=duration_s, robot=robot)
    parameters["controller"].update({"adaptation": adaptation, **controller})
    return run_offline(parameters)


def _estimates(log):
    columns = [log.labels.index(label) for label in log.labels if label.startswith("p_hat/")]
    return log.internals[:, columns]


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("adaptation", ["projected", "bregman"])
def test_consistent_adaptations_keep_every_link_a_real_body_on_every_step(robot, adaptation):
    log = _run(robot, "robust_adaptive_pid_unknown", adaptation)
    estimates = _estimates(log)
    smallest = consistency.smallest_eigenvalues(estimates)
    assert smallest.shape == (log.t.size, len(log.joint_names))
    floor = 1e-8 if adaptation == "projected" else 0.0      # the default projection_floor
    assert np.all(smallest > 0), smallest.min()
    assert np.all(smallest[1:] >= floor * (1 - 1e-6)), smallest[1:].min()     # P̂(0): the URDF's own
    # the estimate moved, and it started from the URDF's own P (p_hat0 unset)
    np.testing.assert_allclose(estimates[0], load_arm(robot).parameters())
    assert np.abs(estimates[-1] - estimates[0]).max() > 1e-3
    gradient = _run(robot, "robust_adaptive_pid_unknown", "gradient", p_hat0=load_arm(robot).parameters().tolist())
    assert np.mean(np.all(consistency.smallest_eigenvalues(_estimates(gradient)) > 0, axis=1)) < 1.0


def test_the_bregman_estimate_in_the_bag_is_a_body_for_pinocchio(tmp_path):
    """``simulate --output`` on the UR5 with bregman: /controller/internals read by rosbags (not
    our reader), each link's P̂ turned into a pseudo-inertia by Pinocchio: positive definite on
    every sample; analyze says 100 %."""
    from rosbags.highlevel import AnyReader

    command = [sys.executable, "-m", "robust_pid_control.cli.simulate", "--robot", "ur5", "--law",
               "adaptive_pd_known", "--duration", "0.5", "--output", str(tmp_path), "--json"]
    config_file = tmp_path / "bregman.yaml"
    config_file.write_text("/**/controller:\n  ros__parameters:\n    adaptation: bregman\n")
    result = subprocess.run([*command, "--config", str(config_file)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    bag = tmp_path / "adaptive_pd_known"
    samples = 0
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == "/controller/internals"]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            values = dict(zip(msg.name, msg.position, strict=True))
            p_hat = np.array([values[f"p_hat/p{i + 1}"] for i in range(60)])
            for link in range(6):
                pseudo = pin.PseudoInertia.FromDynamicParameters(p_hat[10 * link:10 * link + 10]).toMatrix()
                assert np.linalg.eigvalsh(pseudo)[0] > 0
            samples += 1
    assert samples == 1000
    analyzed = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.analyze", str(bag), "--json"],
                              capture_output=True, text=True, timeout=300)
    assert analyzed.returncode == 0, analyzed.stderr
    assert '"consistent_fraction": 1.0' in analyzed.stdout


@pytest.mark.parametrize(("law", "rate_hz", "gain"), [("robust_adaptive_pid_known", 8000, 1.0),
                                                      ("robust_adaptive_pid_known", 2000, 10.0),
                                                      ("adaptive_pd_known", 4000, 100.0)])
def test_lyapunov_12_with_the_bregman_term_does_not_increase_on_any_step(law, rate_hz, gain):
    """(12) with Σᵢ γᵢ d(Jᵢ ‖ Ĵᵢ) in place of ½ P̃ᵀΦ⁻¹P̃, the known-bound laws on the UR5 with its
    payload: V_{k+1} ≤ V_k on every step of 1 s, and V falls (by 8 % at γ = 100, where γ d(J ‖ Ĵ)
    dominates V and moves slowly; by more than half at γ = 1). The step adds a second-order term
    ≥ 0 to V, γ d(Ĵ ‖ Ĵ⁺) (test_consistency's three-point identity), as (10) does; it shrinks with
    T² and with 1/γ. With γ = 1, PID at 2 and 4 kHz rises on 38 and 20 steps by ≤ 8.5e-6 V, PD on
    66, 64, 52, 15 steps at 2, 4, 8, 16 kHz; γ = 10: PID never at 2–8 kHz, PD still 71/59/25 at
    2/4/8 kHz; γ = 100: PD twice at 2 kHz, never at 4 and 8 (docs/results.md). Under gradient
    (10) the same runs fall on every step at all these rates."""
    log = _robot_loop("ur5", law, 1.0, rate_hz, effort_limit=False,
                      controller={"adaptation": "bregman", "bregman_gain": [gain]})
    V = log.internals[:, log.labels.index("lyapunov")]
    assert np.all(np.isfinite(V))
    assert np.all(np.diff(V) <= 1e-12 * V[:-1])
    assert V[-1] < 0.95 * V[0]


def test_the_bregman_lyapunov_term_is_the_log_det_divergence_weighted_by_gamma():
    rng = np.random.default_rng(3)
    truth = load_arm("ur5").parameters()
    estimate = consistency.project(truth + 0.05 * rng.normal(size=truth.size), 1e-4)
    gains = rng.uniform(0.5, 2.0, size=6)
    per_link = [consistency.log_det_divergence(estimate[10 * i:10 * i + 10], truth[10 * i:10 * i + 10])
                for i in range(6)]
    assert consistency.bregman_lyapunov_term(estimate, truth, gains) == pytest.approx(gains @ per_link, rel=1e-10)


def _law(robot="ur5", **settings):
    parameters = experiment_parameters("adaptive_pd_known", robot=robot)["controller"]
    return config.law_from({**parameters, **settings})


@pytest.mark.parametrize(("settings", "message"), [
    ({"adaptation": "bregmann"}, "adaptation = 'bregmann': must be one of gradient, projected, bregman"),
    ({"adaptation": "projected", "projection_floor": 0.0}, "projection_floor = 0.0: must be a finite number > 0"),
    ({"adaptation": "bregman", "bregman_gain": [1.0, -1.0, 1.0, 1.0, 1.0, 1.0]}, "bregman_gain = .*> 0"),
    ({"adaptation": "bregman", "bregman_gain": [1.0, 2.0]}, r"bregman_gain = \[1.0, 2.0\]: .*or 6 of them"),
    ({"adaptation": "bregman", "p_hat0": [0.0] * 60}, "p_hat0 is not a real body \\(link 1's .* smallest "
                                                       "eigenvalue 0 <= 0\\)"),
    ({"adaptation": "projected", "parameterization": "base"}, "needs barycentric parameters"),
])
def test_bad_adaptation_settings_are_refused_naming_the_parameter(settings, message):
    with pytest.raises((GainError, ValueError), match=message):
        _law(**settings)


def test_adaptation_does_not_apply_to_the_papers_closed_form_arm(tmp_path):
    parameters = experiment_parameters("adaptive_pd_known")["controller"]
    with pytest.raises(ValueError, match="the paper's closed-form arm and base parameters adapt by gradient only"):
        config.law_from({**parameters, "adaptation": "bregman"})
    config_file = tmp_path / "projected.yaml"
    config_file.write_text("/**/controller:\n  ros__parameters:\n    adaptation: projected\n")
    result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", "--duration", "0.01",
                             "--config", str(config_file)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "adaptation = 'projected' needs barycentric" in result.stderr


def test_a_switch_from_a_gradient_law_projects_its_estimate_onto_a_body():
    gradient = _law(adaptation="gradient")
    gradient.parameter_estimate = np.zeros(60)          # the paper's P̂(0): no body
    warnings = []
    consistent = make_law("robust_adaptive_pid_known", gradient.model,
                          config.law_settings({**experiment_parameters("robust_adaptive_pid_known", robot="ur5")
                                               ["controller"], "adaptation": "bregman"}), warn=warnings.append)
    consistent.carry_over_from(gradient)
    assert consistency.smallest_eigenvalues(consistent.parameter_estimate).min() == pytest.approx(1e-8)
    assert "not a real body" in warnings[0] and "projection" in warnings[0]
