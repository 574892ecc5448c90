"""Physical consistency of a run's P̂ (issue 24), from ``RunSignals`` only: for a URDF robot's
barycentric estimate (10 per link), each link's smallest pseudo-inertia eigenvalue over time,
whether P̂ is a real body, and two distances from the true P that respect the geometry of inertia
(the log-det divergence and the affine-invariant distance, both frame-independent; +inf while P̂
is not a body) next to the Euclidean ‖P̂ − P‖/‖P‖ of the estimate figure."""

from dataclasses import dataclass

import numpy as np

from robust_pid_control.core import consistency

PARAMETERS_PER_BODY = consistency.PARAMETERS_PER_LINK  # m, m·c (3), inertia (6)


@dataclass(frozen=True)
class ConsistencySeries:
    """At ``t`` (M,) s: ``estimates`` (M, 10 L); ``smallest`` (M, L) eigenvalue of each link's Ĵ;
    ``consistent`` (M,); ``true`` P and the affine-invariant ``distance`` (M,) from it, or None
    when it is unknown."""
    t: np.ndarray
    links: list
    estimates: np.ndarray
    smallest: np.ndarray
    consistent: np.ndarray
    true: np.ndarray
    distance: np.ndarray


def parameter_groups(run, size):
    """[(name, slice)] of the entries of P̂: one per link for a URDF robot's barycentric P
    (10 per link, in joint order), else one group "P̂" of all."""
    parameterization = run.parameters.get("controller", {}).get("parameterization", "barycentric")
    n = len(run.joint_names)
    if parameterization == "barycentric" and size == PARAMETERS_PER_BODY * n:
        return [(f"link {j + 1} ({joint})", slice(PARAMETERS_PER_BODY * j, PARAMETERS_PER_BODY * (j + 1)))
                for j, joint in enumerate(run.joint_names)]
    return [("P̂", slice(0, size))]


def consistency_series(run):
    """The series of a barycentric URDF estimate, else None (the paper's p1..p5, base parameters)."""
    labels = run.estimate_labels()
    groups = parameter_groups(run, len(labels))
    if len(groups) < 2 or run.internals_t.size == 0:
        return None
    estimates = np.column_stack([run.internals[label] for label in labels])
    finite = np.all(np.isfinite(estimates), axis=1)
    estimates, t = estimates[finite], run.internals_t[finite]
    smallest = consistency.smallest_eigenvalues(estimates)
    true = run.parameter_true
    known = true is not None and len(true) == len(labels) and consistency.is_consistent(true)
    return ConsistencySeries(
        t=t, links=[name for name, _ in groups], estimates=estimates, smallest=smallest,
        consistent=np.all(smallest > 0.0, axis=1), true=np.asarray(true) if known else None,
        distance=consistency.affine_invariant_distance(estimates, true) if known else None)


def consistency_summary(series):
    """The ``consistency`` entry of ``analyze --json``: ``core.consistency.estimate_summary`` (as a
    sweep's rows have it) plus each link's smallest eigenvalue, lowest seen and final."""
    return {**consistency.estimate_summary(series.estimates, series.true, series.smallest),
            "smallest_eigenvalue_per_link_min": series.smallest.min(axis=0).tolist(),
            "smallest_eigenvalue_per_link_final": series.smallest[-1].tolist()}


def format_consistency(summary):
    """One line for the text report."""
    fraction = summary["consistent_fraction"]
    worst = min(summary["smallest_eigenvalue_per_link_final"])
    text = (f"P̂ a real body (every link's pseudo-inertia p.d.) in {100 * fraction:.3g} % of samples; "
            f"final smallest eigenvalue {worst:.3g}")
    if "affine_invariant_distance_final" in summary:
        text += (f"; final distance to P: affine-invariant {summary['affine_invariant_distance_final']:.4g}, "
                 f"log-det {summary['log_det_divergence_final']:.4g}")
    return text
