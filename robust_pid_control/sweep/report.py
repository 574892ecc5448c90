"""The statistics of a sweep: per law and factor level the median and IQR of every metric, and
for each paper pair (PID law / its PD baseline, same bound) the paired ratio PID/PD per case
with a bootstrap 95 % confidence interval of its median. Computation only: ``sweep_report``
returns a ``SweepReport``, ``markdown`` its report.md; output.py writes them (and plots.py's figures).

Continuous random factors are cut into ``BINS`` quantile bins (equal numbers of scenarios; the
edges are in the report) and each bin is shown at its median draw: a payload drawn uniform in
[0, 0.5] kg has levels like 0.0652, 0.184, 0.305, 0.446 — the medians of the bins [0.001, 0.12),
[0.12, 0.25), … — not values anyone chose. Grid factors' levels are their values. Diverged
scenarios count as diverged and are left out of the medians; a ratio needs both laws of the pair
to have finished.
"""

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from robust_pid_control.analysis.tables import METRIC_LABELS
from robust_pid_control.core.metrics import METRIC_NAMES
from robust_pid_control.sweep.store import pyarrow_modules

PAIRS = (("robust_adaptive_pid_known", "adaptive_pd_known"), ("robust_adaptive_pid_unknown", "adaptive_pd_unknown"))
HEADLINE = ("rms_error", "rms_error_after_transient", "max_error_after_transient", "torque_variation_per_s")
BINS = 4
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


@dataclass
class Level:
    """One factor level: its value, and per law {metric: {median, q25, q75, n}} and diverged count;
    per pair {metric: {median, low, high, n, pid_better}} of the ratio PID/PD."""

    factor: str
    value: object
    laws: dict = field(default_factory=dict)
    ratios: dict = field(default_factory=dict)


@dataclass
class SweepReport:
    scenarios: int
    laws: list
    metrics: list
    pairs: list
    levels: list          # [Level]; factor "all" is the whole design
    factors: dict         # {factor: "grid" | "binned"}
    distributions: dict = field(default_factory=dict)  # {factor: the spec's {kind: argument}}
    bin_edges: dict = field(default_factory=dict)      # {binned factor: its BINS + 1 quantile edges}


# The unit of each factor's values (None: a count, a seed or a word); factor_table's factors.
FACTOR_UNITS = {"disturbance_scale": "×", "disturbance_type": None, "disturbance_seed": None, "payload": "kg",
                "control_rate_hz": "Hz", "gain_scale": "×", "initial_position_offset": "rad",
                "position_noise_sigma": "rad", "velocity_noise_sigma": "rad/s", "noise_seed": None,
                "duration": "s", "transient": "s", "initial_estimate_error": "–", "initial_estimate_seed": None,
                "adaptation": None}
FACTOR_PREFIX_UNITS = {"nominal_error.": "relative", "initial_position_offset.": "rad"}


def factor_unit(name):
    """The unit of factor ``name``'s values, or None (seeds, words)."""
    prefix = next((unit for start, unit in FACTOR_PREFIX_UNITS.items() if name.startswith(start)), None)
    return prefix if prefix is not None else FACTOR_UNITS.get(name)


def factor_label(name):
    """"payload [kg]", "disturbance_type"."""
    unit = factor_unit(name)
    return f"{name} [{unit}]" if unit else name


def metric_parts(metric):
    """("RMS e after transient", "rad", "joint1") of a ``<metric>/<joint>`` column."""
    name, joint = metric.split("/", 1)
    label, unit = METRIC_LABELS[name]
    return label, unit, joint


def bootstrap_median(values, rng, resamples=BOOTSTRAP_RESAMPLES, confidence=CONFIDENCE):
    """(median, low, high): the percentile bootstrap interval of the median of ``values``."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan, math.nan, math.nan
    draws = rng.integers(0, values.size, size=(resamples, values.size))
    medians = np.median(values[draws], axis=1)
    tail = 100 * (1 - confidence) / 2
    return float(np.median(values)), float(np.percentile(medians, tail)), float(np.percentile(medians, 100 - tail))


def _summary(values):
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"median": math.nan, "q25": math.nan, "q75": math.nan, "n": 0}
    q25, median, q75 = np.percentile(finite, (25, 50, 75))
    return {"median": float(median), "q25": float(q25), "q75": float(q75), "n": int(finite.size)}


def _levels(values, grid):
    """([(level value, mask)] of a factor column, the bin edges or None for a grid factor)."""
    if grid:
        return [(v, values == v) for v in sorted(set(values.tolist()))], None
    edges = np.quantile(values, np.linspace(0, 1, BINS + 1))
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, BINS - 1)
    levels = [(float(np.median(values[index == b])), index == b) for b in range(BINS) if (index == b).any()]
    return levels, [float(edge) for edge in edges]


def _level(columns, factor, value, mask, laws, metrics, pairs, rng):
    level = Level(factor, value)
    law_column, case_column = columns["law"], columns["case_id"]
    for law in laws:
        rows = mask & (law_column == law)
        ok = rows & ~columns["diverged"]
        level.laws[law] = {"scenarios": int(rows.sum()), "diverged": int((rows & columns["diverged"]).sum()),
                           **{m: _summary(columns[m][ok]) for m in metrics}}
    for pid, pd in pairs:
        pid_rows = mask & (law_column == pid) & ~columns["diverged"]
        pd_rows = (law_column == pd) & ~columns["diverged"]
        _, pid_at, pd_at = np.intersect1d(case_column[pid_rows], case_column[pd_rows], return_indices=True)
        pid_index, pd_index = np.flatnonzero(pid_rows)[pid_at], np.flatnonzero(pd_rows)[pd_at]
        stats = {}
        for m in metrics:
            a, b = columns[m][pid_index], columns[m][pd_index]
            good = np.isfinite(a) & np.isfinite(b) & (b > 0)
            median, low, high = bootstrap_median(a[good] / b[good], rng)
            stats[m] = {"median": median, "low": low, "high": high, "n": int(good.sum()),
                        "pid_better": float(np.mean(a[good] < b[good])) if good.any() else math.nan}
        level.ratios[f"{pid}/{pd}"] = stats
    return level


def sweep_report(results_path, spec, seed=0):
    """The ``SweepReport`` of a results.parquet (``spec``: the normalized spec it was run with)."""
    _, pq = pyarrow_modules()
    table = pq.read_table(results_path)
    columns = {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}
    joints = sorted({name.split("/", 1)[1] for name in columns if name.startswith("rms_error/")})
    metrics = [f"{m}/{j}" for m in METRIC_NAMES for j in joints]
    laws = list(spec["laws"])
    pairs = [pair for pair in PAIRS if set(pair) <= set(laws)]
    rng = np.random.default_rng(seed)
    everything = np.ones(table.num_rows, dtype=bool)
    levels = [_level(columns, "all", "all", everything, laws, metrics, pairs, rng)]
    factors, edges = {}, {}
    renamed = {"duration": "duration_s", "control_rate_hz": "control_rate_hz", "transient": "transient_s"}
    for name, distribution in spec["factors"].items():
        grid = "values" in distribution or "choice" in distribution or "integers" in distribution
        factors[name] = "grid" if grid else "binned"
        values = columns[renamed.get(name, name)]
        factor_levels, bin_edges = _levels(values, grid)
        if bin_edges is not None:
            edges[name] = bin_edges
        for value, mask in factor_levels:
            levels.append(_level(columns, name, value, mask, laws, metrics, pairs, rng))
    return SweepReport(table.num_rows, laws, metrics, [f"{a}/{b}" for a, b in pairs], levels, factors,
                       {name: dict(spec["factors"][name]) for name in factors}, edges)


def _number(value):
    """A metric or a factor level for the tables; a text level (disturbance_type: random) as is."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return value if isinstance(value, str) else f"{value:.3g}"


def _header(metric, unit=True):
    """A table column's title: "RMS e after transient [rad], joint1" (a | in a label escaped)."""
    label, metric_unit, joint = metric_parts(metric)
    label = label.replace("|", "\\|")
    return f"{label} [{metric_unit}], {joint}" if unit else f"{label}, {joint}"


def _level_text(level):
    return "all" if level.factor == "all" else _number(level.value)


def factor_lines(report):
    """The "## Factors" section: each factor's meaning, its draw and how its levels were made."""
    lines = ["## Factors", ""]
    for name, kind in report.factors.items():
        (distribution, argument), = report.distributions.get(name, {"": None}).items()
        unit = factor_unit(name)
        unit_text = f" {unit}" if unit and unit not in ("×", "relative") else ""
        if kind == "grid":
            how = f"{distribution} {argument}{unit_text}: each value is a level"
        else:
            edges = report.bin_edges[name]
            bins = ", ".join(f"[{_number(low)}, {_number(high)}{']' if i == len(edges) - 2 else ')'}"
                             for i, (low, high) in enumerate(itertools.pairwise(edges)))
            levels = ", ".join(_level_text(level) for level in report.levels if level.factor == name)
            how = (f"drawn {distribution} in {argument}{unit_text}, cut into {len(edges) - 1} quantile bins of equal "
                   f"counts {bins}; each level is its bin's median draw ({levels})")
        lines.append(f"- `{factor_label(name)}`: {how}.")
    return [*lines, ""]


def markdown(report, title, figures=()):
    """report.md: the factors and how their levels were made, per factor level the PID/PD ratio
    of the headline metrics with its 95 % CI, the per-law medians [IQR] with units, and links to
    ``figures`` (paths relative to the report)."""
    headline = [m for m in report.metrics if m.split("/")[0] in HEADLINE]
    lines = [f"# Sweep report: {title}", "",
             f"{report.scenarios} scenarios; laws: {', '.join(report.laws)}. Medians over the scenarios of each "
             "level (diverged ones left out and counted); ratio = PID / PD per case (unitless), its median with a "
             f"bootstrap {CONFIDENCE:.0%} CI; 'PID better' = share of cases with PID < PD. All statistics for every "
             "metric are in report.json.", "", *factor_lines(report)]
    for pair in report.pairs:
        lines += [f"## Ratio {pair} (unitless; < 1: the PID law is smaller)", "",
                  "| factor | level | " + " | ".join(_header(m, unit=False) for m in headline) + " |",
                  "|---|---|" + "---|" * len(headline)]
        for level in report.levels:
            cells = []
            for m in headline:
                s = level.ratios[pair][m]
                cells.append(f"{_number(s['median'])} [{_number(s['low'])}, {_number(s['high'])}] "
                             f"({_number(100 * s['pid_better'])} %)" if s["n"] else "—")
            lines.append(f"| {factor_label(level.factor)} | {_level_text(level)} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Per law: median [q25, q75]", "",
              "| factor | level | law | diverged | " + " | ".join(map(_header, headline)) + " |",
              "|---|---|---|---|" + "---|" * len(headline)]
    for level in report.levels:
        for law, stats in level.laws.items():
            cells = [f"{_number(stats[m]['median'])} [{_number(stats[m]['q25'])}, {_number(stats[m]['q75'])}]"
                     for m in headline]
            lines.append(f"| {factor_label(level.factor)} | {_level_text(level)} | {law} | "
                         f"{stats['diverged']}/{stats['scenarios']} | " + " | ".join(cells) + " |")
    if figures:
        lines += ["", "## Figures", ""]
        for path in figures:
            lines += [f"![{path.stem}]({path.parent.name}/{path.name})", ""]
    return "\n".join(lines) + "\n"
