"""What the laws do against real joint effects (issue 23): every law on the UR5 and the Panda (shipped
configs: the unknown payload, the paper's disturbance form) on the model plant and on MuJoCo with the
shipped armature + damping + friction; the paper arm with friction added. Prints a markdown table:
worst joint's RMS error after the transient [rad] / worst joint's RMS τ [N·m].

    .venv/bin/python bench/mujoco_effects.py [--duration 5]
"""

import argparse

from robust_pid_control.core.config import loop_parameters
from robust_pid_control.core.laws import LAWS
from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.core.simulation import DivergenceError

# The paper arm has no shipped effects: Coulomb friction 2 N·m (twice the paper's constant disturbance
# part) and damping 0.5 N·m·s/rad per joint, armature 0.
PAPER_ARM_EFFECTS = {"mujoco.frictionloss": [2.0, 2.0], "mujoco.damping": [0.5, 0.5]}


def cell(robot, law, plant, duration, extra):
    parameters = experiment_parameters(law, [], duration, None, robot, plant=plant)
    if plant == "mujoco":
        parameters["arm_sim"].update(extra)
    try:
        metrics = summarize(run_offline(loop_parameters(parameters), warn=False))["metrics"]
    except DivergenceError as error:
        return f"stopped at {error.t_s:.2f} s"
    return f"{max(metrics['rms_error_after_transient']):.4f} / {max(metrics['rms_torque']):.1f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0)
    args = parser.parse_args()
    print("| robot | law | model plant | MuJoCo + effects |\n|---|---|---|---|")
    for robot, extra in (("ur5", {}), ("panda", {}), (None, PAPER_ARM_EFFECTS)):
        for law in LAWS:
            row = [cell(robot, law, plant, args.duration, extra) for plant in ("model", "mujoco")]
            print(f"| {robot or 'paper arm'} | {law} | {row[0]} | {row[1]} |", flush=True)


if __name__ == "__main__":
    main()
