"""The paper's claims, measured offline (the same loop the ROS nodes run, bit for bit).

    .venv/bin/python bench/paper_claims.py

1. The paper's scenario (10 s, 2 kHz): PID law / adaptive PD law per metric, known and unknown bound.
2. Longer horizon (30 s): is the PID law's late error smaller once the slow mode has decayed?
3. Larger disturbances (u scaled by 1, 2, 4, 8): which law tolerates more ("enlarged tolerable
   disturbances")?
4. Sampling: does the sampled loop diverge at 1 kHz and hold at 1.5 and 2 kHz?
5. Chattering: torque variation with the paper's sgn() against a boundary layer.
Prints Markdown tables (docs/results.md quotes them).
"""

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.core.simulation import DivergenceError

PAIRS = (("known", "robust_adaptive_pid_known", "adaptive_pd_known"),
         ("unknown", "robust_adaptive_pid_unknown", "adaptive_pd_unknown"))
METRICS = ("rms_error", "rms_error_after_transient", "max_error_after_transient", "rms_velocity_error",
           "rms_torque", "max_torque", "torque_variation_per_s")


def summary(law, duration=10.0, rate=2000.0, transient=1.0, effort_limit=None, **overrides):
    parameters = experiment_parameters(law, duration_s=duration, control_rate_hz=rate)
    for name, value in overrides.items():
        node, key = name.split("__")
        parameters[node][key.replace("_DOT_", ".")] = value
    if effort_limit is not None:
        parameters["arm_sim"]["effort_limit"] = [effort_limit] * 2
        parameters["controller"]["effort_limit"] = [effort_limit] * 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return summarize(run_offline(parameters, warn=lambda _m: None), transient)


def fmt(values):
    return " / ".join(f"{v:.3g}" for v in values)


def ratio(a, b):
    return " / ".join(f"{x / y:.2f}" if y else "n/a" for x, y in zip(a, b, strict=True))


def parameter_error(s):
    estimate, true = np.array(s["metrics"]["parameter_estimate_final"]), np.array(s["metrics"]["parameter_true"])
    return float(np.linalg.norm(estimate - true))


def claim_1():
    print("## 1. The paper's scenario, 10 s at 2 kHz (joint1 / joint2)\n")
    print("| metric | bound | PID law | PD law | PID / PD |\n|---|---|---|---|---|")
    for bound, pid, pd in PAIRS:
        a, b = summary(pid), summary(pd)
        for name in METRICS:
            print(f"| {name} | {bound} | {fmt(a['metrics'][name])} | {fmt(b['metrics'][name])} | "
                  f"{ratio(a['metrics'][name], b['metrics'][name])} |")
        print(f"| ‖P̂(10) − P‖ | {bound} | {parameter_error(a):.3g} | {parameter_error(b):.3g} | "
              f"{parameter_error(a) / parameter_error(b):.2f} |")
        if "final_estimates" in a:
            print(f"| b̂(10) | {bound} | {a['final_estimates']['b_hat']:.3g} | "
                  f"{b['final_estimates']['b_hat']:.3g} | |")
    for law in ("pd_gravity", "computed_torque"):
        s = summary(law)
        print(f"| rms_error_after_transient | reference: {law} | {fmt(s['metrics']['rms_error_after_transient'])} "
              f"| | |")
    print()


def claim_2():
    print("## 2. Longer horizon, 30 s: RMS error over the last 10 s (joint1 / joint2) and b̂(30)\n")
    print("| bound | variant | PID law | PD law | PID / PD | b̂(30) PID / PD |\n|---|---|---|---|---|---|")
    variants = (("paper, 2 kHz", {}), ("paper, 10 kHz", {"rate": 10000.0}),
                ("2 kHz, ε floor 0.1 + leakage 0.5", {"controller__epsilon_floor": 0.1,
                                                       "controller__bound_leakage": 0.5}))
    for bound, pid, pd in PAIRS:
        for variant, options in variants if bound == "unknown" else variants[:1]:
            a = summary(pid, duration=30.0, transient=20.0, **options)
            b = summary(pd, duration=30.0, transient=20.0, **options)
            key = "rms_error_after_transient"
            bounds = (f"{a['final_estimates']['b_hat']:.3g} / {b['final_estimates']['b_hat']:.3g}"
                      if "final_estimates" in a else "")
            print(f"| {bound} | {variant} | {fmt(a['metrics'][key])} | {fmt(b['metrics'][key])} | "
                  f"{ratio(a['metrics'][key], b['metrics'][key])} | {bounds} |")
    print()


def claim_3():
    print("## 3. Larger disturbances: u = s·([1, 1]ᵀ + 2e + 5ė), late RMS error (joint1 / joint2)\n")
    print("| s | " + " | ".join(law for _b, pid, pd in PAIRS for law in (pid, pd)) + " |")
    print("|---|" + "---|" * 4)
    for scale in (1.0, 2.0, 4.0, 8.0):
        overrides = {"arm_sim__disturbance_DOT_constant": [scale, scale],
                     "arm_sim__disturbance_DOT_error_gain": 2.0 * scale,
                     "arm_sim__disturbance_DOT_velocity_error_gain": 5.0 * scale}
        cells = []
        for _bound, pid, pd in PAIRS:
            for law in (pid, pd):
                try:
                    cells.append(fmt(summary(law, **overrides)["metrics"]["rms_error_after_transient"]))
                except DivergenceError:
                    cells.append("diverges")
        print(f"| {scale:g} | " + " | ".join(cells) + " |")
    print()


def claim_4():
    print("## 4. Sampling: the paper's gains at 1, 1.5 and 2 kHz (no effort limit)\n")
    print("| rate | " + " | ".join(law for _b, pid, pd in PAIRS for law in (pid, pd)) + " |")
    print("|---|" + "---|" * 4)
    for rate in (1000.0, 1500.0, 2000.0):
        cells = []
        for _bound, pid, pd in PAIRS:
            for law in (pid, pd):
                try:
                    late = summary(law, duration=3.0, rate=rate, effort_limit=1e12)["metrics"]
                    cells.append(f"stable, late RMS e {fmt(late['rms_error_after_transient'])}")
                except DivergenceError as error:
                    cells.append("diverges" + (f" (t = {error.args[0].split('t = ')[1].split(' s')[0]} s)"
                                               if "t = " in error.args[0] else ""))
        print(f"| {rate:g} Hz | " + " | ".join(cells) + " |")
    print()


def claim_5():
    print("## 5. Chattering: torque variation per second (N·m/s) with sgn() and a boundary layer\n")
    print("| law | sgn() (paper) | boundary_layer 0.05 | late RMS e, sgn | late RMS e, layer |\n|---|---|---|---|---|")
    for law in ("robust_adaptive_pid_known", "adaptive_pd_known"):
        a, b = summary(law), summary(law, controller__boundary_layer=0.05)
        print(f"| {law} | {fmt(a['metrics']['torque_variation_per_s'])} | "
              f"{fmt(b['metrics']['torque_variation_per_s'])} | {fmt(a['metrics']['rms_error_after_transient'])} | "
              f"{fmt(b['metrics']['rms_error_after_transient'])} |")
    for law in ("robust_adaptive_pid_unknown", "adaptive_pd_unknown"):
        a = summary(law)
        b = summary(law, controller__epsilon_floor=0.1, controller__bound_leakage=0.5)
        print(f"| {law} (layer: ε floor 0.1, leakage 0.5) | {fmt(a['metrics']['torque_variation_per_s'])} | "
              f"{fmt(b['metrics']['torque_variation_per_s'])} | {fmt(a['metrics']['rms_error_after_transient'])} | "
              f"{fmt(b['metrics']['rms_error_after_transient'])} |")
    print()


if __name__ == "__main__":
    for claim in (claim_1, claim_2, claim_3, claim_4, claim_5):
        claim()

