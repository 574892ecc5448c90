"""Batches (core/batch.py, core/plant_batch.py): a single run is a batch of one through the same kernels, so a law's
``update`` and a LawBatch holding copies of it, the plant's ``step`` and a batch of plants, and
batches of many different scenarios agree to the bit on the paper's arm; any ``ManipulatorModel``
(n joints, no batched methods) runs through the same code scenario by scenario."""

import numpy as np
import pytest
from test_core_edges import ArrayOnlyArm

from robust_pid_control.core.batch import LawBatch, ModelBatch, SingleModelBatch, TwoLinkBatch, model_batch
from robust_pid_control.core.disturbance import (
    AffineDisturbance,
    NoDisturbance,
    RandomDisturbance,
    SinusoidalDisturbance,
)
from robust_pid_control.core.laws import LAWS, PAPER_LAWS, make_law
from robust_pid_control.core.model import ManipulatorModel, TwoLinkPlanarArm
from robust_pid_control.core.noise import SensorNoise
from robust_pid_control.core.plant_batch import DisturbanceBatch, PlantKernel
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, DivergenceError, simulate_batch, simulate_loop

pytestmark = pytest.mark.core

DT = 0.0005
TRAJECTORY = SampledTrajectory.from_reference(CosineReference(), 1.0, 0.001)
PHI_FULL = [5.0, 1.0, 0.0, 1.0, 4.0, 0.5, 0.0, 0.5, 3.0]
VARIANTS = [{}, {"phi": PHI_FULL}, {"boundary_layer": 0.05}, {"epsilon_floor": 0.1, "bound_leakage": 0.5},
            {"kp": [800.0, 500.0], "kd": [150.0, 120.0], "gamma": 3.0, "p_hat0": [0.5, 0.1, 0.2]}]
ARMS = [TwoLinkPlanarArm(), TwoLinkPlanarArm(r1=1.2, m2=0.8), TwoLinkPlanarArm(r2=0.6, m1=0.3, g=9.7)]


def varying_states(count, seed=5):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), CosineReference().sample(k * DT)) for k in range(count)]


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("settings", VARIANTS)
def test_a_law_and_a_batch_of_one_agree_to_the_bit(name, settings):
    """A law's ``update`` steps its own state row in place; a LawBatch of it copies the state
    in (``load``) and out (``store``): τ, every internal (V included) and the state agree."""
    law, copy = (make_law(name, ARMS[1], settings, truth=(ARMS[0], 12.0)) for _ in range(2))
    batch = LawBatch([copy])
    n = law.n
    for q, qd, reference in varying_states(200):
        internals = batch.step(q[None], qd[None], *(np.asarray(v, dtype=float)[None] for v in reference), DT)
        assert np.array_equal(law.update(q, qd, reference, DT), internals[0, 4 * n:5 * n])
        assert np.array_equal(law.snapshot(), internals[0])
    batch.store([copy])
    assert np.array_equal(law.state, copy.state)
    if law.adaptive:
        assert np.array_equal(law.parameter_estimate, copy.parameter_estimate)
        assert not np.array_equal(law.parameter_estimate, make_law(name, ARMS[1], settings).parameter_estimate)


@pytest.mark.parametrize("name", list(LAWS))
def test_a_batch_of_different_laws_equals_each_law_run_alone(name):
    """Each scenario its own gains and nominal model: the batch's τ and state are each law's own."""
    laws = [make_law(name, arm, settings) for arm in ARMS for settings in VARIANTS
            if name in ("pd_gravity", "computed_torque") or "phi" not in settings]
    alone = [make_law(name, law.model, {k: law.settings[k] for k in VARIANTS[4]} | {
        k: law.settings[k] for k in ("boundary_layer", "epsilon_floor", "bound_leakage")}) for law in laws]
    batch = LawBatch(laws)
    for q, qd, reference in varying_states(100, seed=7):
        qs = np.array([q + 0.01 * i for i in range(len(laws))])
        refs = [np.tile(np.asarray(v, dtype=float), (len(laws), 1)) for v in reference]
        tau = batch.step(qs, np.tile(qd, (len(laws), 1)), *refs, DT)[:, 8:10]      # τ: columns 4n:5n
        for i, law in enumerate(alone):
            assert np.array_equal(tau[i], law.update(qs[i], qd, reference, DT)), i
    batch.store(laws)
    for law, single in zip(laws, alone, strict=True):
        if law.adaptive:
            assert np.array_equal(law.parameter_estimate, single.parameter_estimate)
        if law.bound_adaptive:
            assert (law.bound_estimate, law.epsilon) == (single.bound_estimate, single.epsilon)


@pytest.mark.parametrize("disturbance", [AffineDisturbance((1.0, -2.0), 3.0, 4.0),
                                         SinusoidalDisturbance((2.0, 1.0), 5.0), RandomDisturbance((3.0, 3.0), seed=4)])
@pytest.mark.parametrize("substeps", [1, 3])
def test_batched_rk4_equals_each_plant_and_the_array_form(disturbance, substeps):
    """The kernel's batch of three arms, each arm's own ``step`` (a batch of one) and the array
    form of the same stages over the models' methods (``ModelBatch``, as for URDF arms)."""
    plants = [ArmPlant(arm, disturbance, TRAJECTORY, substeps) for arm in ARMS]
    rng = np.random.default_rng(2)
    q, qd, tau = rng.uniform(-1, 1, (3, 2)), rng.uniform(-2, 2, (3, 2)), rng.uniform(-20, 20, (3, 2))
    for t_ns in (0, 123_500_000, 999_000_000):
        batched, array_form = (PlantKernel(models, DisturbanceBatch([disturbance] * 3, 2), substeps, 500_000).step(
            t_ns, TRAJECTORY, q, qd, tau) for models in (TwoLinkBatch(ARMS), ModelBatch(ARMS)))
        for i, plant in enumerate(plants):
            single = plant.step(t_ns, 500_000, q[i], qd[i], tau[i])
            for a, b, c in zip(single, (batched[0][i], batched[1][i]), (array_form[0][i], array_form[1][i]),
                               strict=True):
                assert np.array_equal(a, b) and np.array_equal(a, c)


def test_closed_form_batch_equals_the_models_own_array_methods():
    batch, generic = TwoLinkBatch(ARMS), ModelBatch(ARMS)
    rng = np.random.default_rng(9)
    q, qd, a, b = (rng.uniform(-2, 2, (3, 2)) for _ in range(4))
    assert np.array_equal(batch.regressor(q, qd, a, b), generic.regressor(q, qd, a, b))
    assert np.array_equal(batch.forward_dynamics(q, qd, a), generic.forward_dynamics(q, qd, a))
    for method, args in (("mass_matrix", (q,)), ("coriolis_matrix", (q, qd)), ("gravity_vector", (q,))):
        assert np.allclose(getattr(batch, method)(*args), getattr(generic, method)(*args), rtol=1e-15, atol=1e-15)
    assert type(model_batch(ARMS)) is TwoLinkBatch and type(model_batch([ArrayOnlyArm()] * 2)) is ModelBatch
    # One generic model: its methods on row 0 directly, the same numbers as the generic form.
    single, arm = model_batch([ArrayOnlyArm()]), ArrayOnlyArm()
    assert type(single) is SingleModelBatch
    one = [v[:1] for v in (q, qd, a, b)]
    for method, args in (("regressor", one), ("forward_dynamics", one[:3]), ("mass_matrix", one[:1]),
                         ("coriolis_matrix", one[:2]), ("gravity_vector", one[:1])):
        assert np.array_equal(getattr(single, method)(*args), getattr(ModelBatch([arm]), method)(*args)), method


@pytest.mark.parametrize("name", list(LAWS))
def test_simulate_batch_reproduces_simulate_loop_to_the_bit(name):
    """Three different plants, nominal models, disturbances, initial states and sensor noises."""
    noises = [None, SensorNoise(1e-3, 1e-2, seed=3), SensorNoise(0.0, 5e-3, seed=4)]
    disturbances = [AffineDisturbance(), AffineDisturbance((2.0, 0.5), 4.0, 1.0), AffineDisturbance((0.0, 0.0), 0, 0)]
    laws, plants, logs = [], [], []
    for i, arm in enumerate(ARMS):
        nominal = ARMS[(i + 1) % 3]
        limit = [2000.0, 60.0 + 40 * i]
        for batch_side in (True, False):
            law = make_law(name, nominal, VARIANTS[i % 3] if "phi" not in VARIANTS[i % 3] else {})
            plant = ArmPlant(arm, disturbances[i], TRAJECTORY, effort_limit=limit, sensor_noise=noises[i])
            if batch_side:
                laws.append(law)
                plants.append(plant)
            else:
                logs.append(simulate_loop(plant, ControllerStep(law, TRAJECTORY, limit), [0.6 + 0.1 * i, 0.3],
                                          [0.0, 0.1 * i], 500_000, 600_000_000, ["j1", "j2"]))
    run = simulate_batch(laws, plants, TRAJECTORY, [[0.6 + 0.1 * i, 0.3] for i in range(3)],
                         [[0.0, 0.1 * i] for i in range(3)], 500_000, 1200)
    for i, log in enumerate(logs):
        assert np.array_equal(run.q[:, i], log.q) and np.array_equal(run.qd[:, i], log.qd)
        assert np.array_equal(run.tau[:, i], log.tau) and np.array_equal(run.q_d, log.q_d)
        assert np.array_equal(run.final_q[i], log.final_q)
        if laws[i].adaptive:
            p_hat = [j for j, label in enumerate(log.labels) if label.startswith("p_hat/")]
            assert np.array_equal(run.last["parameter_estimate"][i], log.internals[-1, p_hat])
    assert np.isnan(run.diverged_at_s).all()


class ThreeMasses(ManipulatorModel):
    """Three decoupled joints: M = diag(P), C = 0, G_i = P_i g cos q_i, so Ψ = diag(q̈k_i + g cos q_i)."""

    n_joints = n_parameters = 3

    def __init__(self, masses=(1.0, 2.0, 0.5), g=9.81):
        self.p, self.g = np.array(masses, dtype=float), g

    def mass_matrix(self, q):
        return np.diag(self.p)

    def coriolis_matrix(self, q, qd):
        return np.zeros((3, 3))

    def gravity_vector(self, q):
        return self.p * self.g * np.cos(q)

    def regressor(self, q, qd, qd_k, qdd_k):
        return np.diag(qdd_k + self.g * np.cos(q))

    def parameters(self):
        return self.p.copy()


@pytest.mark.parametrize("name", list(LAWS))
def test_any_n_joint_model_runs_through_the_same_code_alone_and_batched(name):
    """A 3-joint model without batched methods: ``update``/``step`` (a batch of one) and a batch of
    two (scenario by scenario through the model's methods) give the same run; it tracks."""
    model = ThreeMasses()
    settings = {"kp": [100.0] * 3, "kd": [40.0] * 3, "phi": [2.0] * 3}
    trajectory = SampledTrajectory.from_reference(CosineReference((0.5,) * 3, (1.0,) * 3, (0.0,) * 3, (0.0,) * 3),
                                                  2.0, 0.001)
    def plant():
        return ArmPlant(model, AffineDisturbance((0.5, 0.5, 0.5), 1.0, 1.0), trajectory)
    controller = ControllerStep(make_law(name, model, settings), trajectory, default_period_ns=1_000_000)
    log = simulate_loop(plant(), controller, [0.2] * 3, [0.0] * 3, 1_000_000, 2_000_000_000, ["a", "b", "c"])
    run = simulate_batch([make_law(name, model, settings) for _ in range(2)], [plant(), plant()], trajectory,
                         [[0.2] * 3] * 2, [[0.0] * 3] * 2, 1_000_000, 2000)
    for i in range(2):
        assert np.array_equal(run.q[:, i], log.q) and np.array_equal(run.tau[:, i], log.tau)
    late = log.t >= 1.0
    assert np.abs(log.q - log.q_d)[late].max() < 0.05


def test_an_n_joint_scenario_that_diverges_is_marked_and_the_others_run_on():
    """A batch of a model without batched methods runs in the model loop: the scenario whose gains
    are too high for the period diverges and is marked at the time its single run's DivergenceError
    names (its values then carried on, meaningless); the other scenario is its single run."""
    model = ThreeMasses()
    trajectory = SampledTrajectory.from_reference(CosineReference((0.5,) * 3, (1.0,) * 3, (0.0,) * 3, (0.0,) * 3),
                                                  1.0, 0.001)
    calm, wild = ({"kp": [kp] * 3, "kd": [kd] * 3, "phi": [2.0] * 3} for kp, kd in ((100.0, 40.0), (1e5, 4e3)))

    def plant():
        return ArmPlant(model, AffineDisturbance((0.5, 0.5, 0.5), 1.0, 1.0), trajectory)

    def alone(settings):
        return simulate_loop(plant(), ControllerStep(make_law("adaptive_pd_known", model, settings), trajectory,
                                                     default_period_ns=1_000_000),
                             [0.2] * 3, [0.0] * 3, 1_000_000, 1_000_000_000, ["a", "b", "c"])

    with pytest.raises(DivergenceError) as diverged:
        alone(wild)
    single = alone(calm)
    run = simulate_batch([make_law("adaptive_pd_known", model, settings) for settings in (calm, wild)],
                         [plant(), plant()], trajectory, [[0.2] * 3] * 2, [[0.0] * 3] * 2, 1_000_000, 1000)
    assert np.isnan(run.diverged_at_s[0]) and run.diverged_at_s[1] == diverged.value.t_s > 0
    assert np.array_equal(run.q[:, 0], single.q) and np.array_equal(run.tau[:, 0], single.tau)
    assert np.array_equal(run.last["parameter_estimate"][0], single.internals[-1, 15:18])


def test_a_batch_of_plants_with_different_state_limits_is_refused():
    model = ThreeMasses()
    trajectory = SampledTrajectory.from_reference(CosineReference((0.5,) * 3, (1.0,) * 3, (0.0,) * 3, (0.0,) * 3),
                                                  0.1, 0.001)
    plants = [ArmPlant(model, AffineDisturbance((0.5, 0.5, 0.5), 1.0, 1.0), trajectory, state_limit=limit)
              for limit in (1e6, 0.3)]
    with pytest.raises(ValueError, match="share one state_limit"):
        simulate_batch([make_law("adaptive_pd_known", model, {"kp": [100.0] * 3, "kd": [40.0] * 3, "phi": [2.0] * 3})
                        for _ in range(2)], plants,
                       trajectory, [[0.2] * 3] * 2, [[0.0] * 3] * 2, 1_000_000, 10)


@pytest.mark.parametrize("name", PAPER_LAWS)
@pytest.mark.parametrize("change", ["assign", "reset", "carry_over"])
def test_an_n_joint_law_uses_state_set_between_updates(name, change):
    """A single n-joint law keeps its array state between updates; an assignment of P̂, ∫e, b̂ or ε,
    a reset or a carried-over P̂ between two updates must still be what the next update uses."""
    model = ThreeMasses()
    settings = {"kp": [100.0] * 3, "kd": [40.0] * 3, "phi": [2.0] * 3}
    law, fresh = make_law(name, model, settings), make_law(name, model, settings)
    rng = np.random.default_rng(3)
    states = [(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), [rng.uniform(-1, 1, 3) for _ in range(3)])
              for _ in range(6)]
    for q, qd, reference in states[:5]:
        law.update(q, qd, reference, DT)
    if change == "reset":
        law.reset()
    else:
        source = make_law(name, model, {**settings, "p_hat0": [0.3, -0.2, 0.7]})
        for laws in (law, fresh):
            if change == "assign":
                laws.parameter_estimate, laws.integral_error = [0.3, -0.2, 0.7], [0.01, 0.02, -0.03]
                if laws.bound_adaptive:
                    laws.bound_estimate, laws.epsilon = 2.5, 0.4
            else:               # as a run-time switch: the new law starts afresh with the old P̂
                laws.reset()
                laws.carry_over_from(source)
    q, qd, reference = states[5]
    assert np.array_equal(law.update(q, qd, reference, DT), fresh.update(q, qd, reference, DT))
    assert np.array_equal(law.snapshot(), fresh.snapshot())


def test_a_paper_arm_batch_of_mixed_disturbance_kinds_gives_each_scenarios_single_run():
    """The loop kernel evaluates one disturbance kind per batch; a batch mixing affine, sinusoidal
    and no disturbance runs in the model loop (RK4 stages around the paper arm's q̈ kernel, each
    scenario's u in numpy), and each scenario is its single run (the loop kernel's) to the bit."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 0.5, 0.001)
    disturbances = [AffineDisturbance((0.5, -1.0), 3.0, 2.0), SinusoidalDisturbance((3.0, 2.0), 4.0), NoDisturbance()]

    def plants():
        return [ArmPlant(ARMS[0], disturbance, trajectory, effort_limit=[300.0, 60.0]) for disturbance in disturbances]

    def laws():
        return [make_law("robust_adaptive_pid_unknown", arm) for arm in ARMS]

    run = simulate_batch(laws(), plants(), trajectory, [[0.6, 0.3]] * 3, [[0.1, 0.0]] * 3, 500_000, 1000)
    for i, (law, plant) in enumerate(zip(laws(), plants(), strict=True)):
        single = simulate_loop(plant, ControllerStep(law, trajectory, default_period_ns=500_000), [0.6, 0.3],
                               [0.1, 0.0], 500_000, 500_000_000, ["j1", "j2"])
        for field in ("q", "qd", "tau"):
            assert np.array_equal(getattr(run, field)[:, i], getattr(single, field)), (i, field)
        assert np.array_equal(run.last["parameter_estimate"][i], single.internals[-1, 10:13])
    assert np.isnan(run.diverged_at_s).all()
