"""Command delay: the paper's experiment with each command applied one period late — the loop
through ros2_control's topics (a command computed from update k's state is written at update
k + 1 at the earliest) — against the loop without delay (arm_sim's lockstep).

    .venv/bin/python bench/delay_stability.py [--duration 5]

Offline, the same loop the nodes run (``core.offline.build_loop``), the command delayed by
the plant's ``command_delay_periods``, uncompensated. Prints Markdown tables (docs/architecture.md quotes them):
1. per law and control rate: the sampling margin without and with one period of delay
   (``laws.sampling_margin``), and max |e| after 1 s without delay, with one period of delay at
   the default effort limit (2000 N·m) and with no limit (diverged: the time it did);
2. the K_D (= K_I) that the delayed check accepts at 2 kHz, and how that loop tracks;
3. the unknown-bound laws over 10 s with one period of delay, with and without the ε floor and
   σ-leakage on b̂ (their b̂ only grows and ε → 0 otherwise).
"""

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.laws import SAMPLING_MARGIN_WARNING, sampling_margin
from robust_pid_control.core.offline import build_loop, experiment_parameters
from robust_pid_control.core.simulation import DivergenceError, simulate_loop

LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown", "adaptive_pd_known", "adaptive_pd_unknown",
        "pd_gravity", "computed_torque")
RATES_HZ = (2000.0, 2500.0, 2841.0, 3000.0, 4000.0)
TRANSIENT_S = 1.0


def loop_parameters(law, rate_hz, duration_s, effort_limit=None, kd=None):
    parameters = experiment_parameters(law, duration_s=duration_s, control_rate_hz=rate_hz)
    if effort_limit is not None:
        parameters["arm_sim"]["effort_limit"] = [effort_limit] * 2
        parameters["controller"]["effort_limit"] = [effort_limit] * 2
    if kd is not None:
        parameters["controller"]["kd"] = list(kd)      # ki = [] keeps K_I = K_D, (28)
    return parameters


def outcome(parameters, delay_periods):
    """'max |e| after 1 s' in rad, or 'diverged at t s'."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant, step, arm = build_loop(parameters)
    plant.command_delay_periods = delay_periods
    try:
        log = simulate_loop(plant, step, np.array(arm.initial_position),
                            np.array(arm.initial_velocity), arm.period_ns, arm.duration_ns, arm.joint_names)
    except DivergenceError as error:
        return f"diverged at {str(error).split('t = ')[1].split(' s')[0]} s"
    error = np.abs(log.q - log.q_d)[log.t >= TRANSIENT_S].max()
    return f"{error:.3f}"


def margins(parameters):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, step, arm = build_loop(parameters)
    period_s = arm.period_ns * 1e-9
    return tuple(sampling_margin(step.law, step.law.model, period_s, delay_periods=d) for d in (0, 1))


def safe_kd(law, rate_hz):
    """The paper's K_D scaled down (bisection) until the one-period-delay margin is 1.25."""
    kd = np.array(experiment_parameters(law)["controller"]["kd"], dtype=float)
    low, high = 0.01, 1.0
    for _ in range(40):
        scale = (low + high) / 2
        if margins(loop_parameters(law, rate_hz, 1.0, kd=kd * scale))[1] >= SAMPLING_MARGIN_WARNING:
            low = scale
        else:
            high = scale
    return kd * low


def remedy_table():
    print("\nUnknown-bound laws, 10 s, one period of delay, 2000 N·m limit: max |e| over 1..10 s:\n")
    print("| law | rate Hz | paper (no floor, no leakage) | epsilon_floor 0.1 + bound_leakage 0.5 |")
    print("|---|---|---|---|")
    for law in ("robust_adaptive_pid_unknown", "adaptive_pd_unknown"):
        for rate in (2841.0, 3000.0):
            plain = loop_parameters(law, rate, 10.0)
            remedied = loop_parameters(law, rate, 10.0)
            remedied["controller"].update({"epsilon_floor": 0.1, "bound_leakage": 0.5})
            print(f"| {law} | {rate:.0f} | {outcome(plain, 1)} | {outcome(remedied, 1)} |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="sim time per run, s")
    duration = parser.parse_args().duration
    print(f"Max |e| (rad) over {TRANSIENT_S:g}..{duration:g} s, the paper's experiment and gains (eq. 45).\n")
    print("| law | rate Hz | margin, no delay | margin, 1 period | no delay | 1 period, 2000 N·m limit | "
          "1 period, no limit |")
    print("|---|---|---|---|---|---|---|")
    for law in LAWS:
        for rate in RATES_HZ:
            m0, m1 = margins(loop_parameters(law, rate, duration))
            cells = [outcome(loop_parameters(law, rate, duration), 0),
                     outcome(loop_parameters(law, rate, duration), 1),
                     outcome(loop_parameters(law, rate, duration, effort_limit=1e12), 1)]
            print(f"| {law} | {rate:.0f} | {m0:.2f} | {m1:.2f} | " + " | ".join(cells) + " |", flush=True)
    print("\nK_D = K_I accepted at 2 kHz with one period of delay (margin 1.25), and that loop:\n")
    print("| law | kd | no delay | 1 period, 2000 N·m limit |")
    print("|---|---|---|---|")
    for law in LAWS[:4]:
        kd = safe_kd(law, 2000.0)
        parameters = loop_parameters(law, 2000.0, duration, kd=kd)
        print(f"| {law} | [{kd[0]:.0f}, {kd[1]:.0f}] | {outcome(parameters, 0)} | {outcome(parameters, 1)} |",
              flush=True)
    remedy_table()


if __name__ == "__main__":
    main()
