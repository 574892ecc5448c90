"""The sweep's report and figures, as the user gets them from ``sweep SPEC --output DIR`` (a
subprocess): report.md names units, says how a random factor's draws became levels (bins of
equal counts, each shown at its median draw — checked against the draws in results.parquet),
links every figure it wrote; the figures are screen-sized grids titled in words with units."""

import re

import matplotlib.image
import numpy as np
import pyarrow.parquet as pq
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from test_sweep import SMALL, sweep_cli, write_spec

from robust_pid_control.analysis.tables import METRIC_LABELS
from robust_pid_control.sweep.report import BINS, HEADLINE, factor_label, factor_unit
from robust_pid_control.sweep.robots import ROBOTS
from robust_pid_control.sweep.spec import factor_table

SPEC = {**SMALL, "samples": 8}
MAX_WIDTH, MAX_HEIGHT = 1300, 1300


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    directory = tmp_path_factory.mktemp("sweep_report")
    result = sweep_cli(write_spec(directory / "spec.yaml", SPEC), "--output", directory / "out", "--workers", "1")
    assert result.returncode == 0, result.stderr
    out = directory / "out"
    return out, (out / "report.md").read_text()


def _table_rows(text, heading):
    """The rows of the first table under ``heading``, split on unescaped |."""
    block = text[text.index(heading):].split("\n\n")[1]
    return [re.split(r"(?<!\\)\|", line.strip())[1:-1] for line in block.splitlines()]


def test_every_factor_of_the_robot_has_a_unit_or_is_declared_unitless():
    for robot in ROBOTS.values():
        for name, factor in factor_table(robot).items():     # categorical factors (words) have none
            assert factor_unit(name) is not None or name.endswith("seed") or factor.choices, name


def test_a_random_factors_levels_are_the_medians_of_equal_count_bins_and_the_report_says_so(swept):
    out, report = swept
    payload = pq.read_table(out / "results.parquet").column("payload").to_numpy()
    draws = np.unique(payload)                     # the same draw for every law of a case
    line = next(line for line in report.splitlines() if line.startswith("- `payload [kg]`"))
    assert "drawn uniform in [0.0, 0.5] kg" in line and f"cut into {BINS} quantile bins of equal counts" in line
    bins = [tuple(map(float, pair)) for pair in re.findall(r"\[([-0-9.e]+), ([-0-9.e]+)[)\]]", line)[1:]]
    levels = [float(v) for v in re.search(r"median draw \(([^)]*)\)", line).group(1).split(", ")]
    assert len(bins) == len(levels) == BINS
    assert bins[0][0] == pytest.approx(draws.min(), rel=5e-3) and bins[-1][1] == pytest.approx(draws.max(), rel=5e-3)
    for (low, high), level in zip(bins, levels, strict=True):
        inside = draws[(draws >= low * (1 - 5e-3)) & (draws < high * (1 + 5e-3))]
        assert low <= level <= high
        assert len(inside) >= len(draws) // BINS - 1
        assert level == pytest.approx(np.median(inside), rel=5e-3)
    assert "- `disturbance_scale [×]`: values [1.0, 4.0]: each value is a level." in report


def test_the_report_tables_carry_units_and_keep_their_columns(swept):
    _, report = swept
    per_law = _table_rows(report, "## Per law")
    header = [cell.strip() for cell in per_law[0]]
    units = {f"[{METRIC_LABELS[name][1]}]" for name in HEADLINE}
    assert all(any(unit in cell for unit in units) for cell in header[4:]) and len(header) == 4 + 2 * len(HEADLINE)
    assert "max \\|e\\| after transient [rad], joint1" in header
    assert all(len(row) == len(header) for row in per_law)
    ratio = _table_rows(report, "## Ratio ")
    assert all(len(row) == len(ratio[0]) for row in ratio)
    assert [row[0].strip() for row in ratio[2:]].count(factor_label("payload")) == BINS


def test_the_report_links_every_figure_and_the_figures_read_on_a_screen(swept):
    out, report = swept
    linked = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", report)
    written = sorted(path.relative_to(out).as_posix() for path in (out / "figures").glob("*.png"))
    assert sorted(linked) == written == sorted(f"figures/{name}{kind}.png" for name in ("disturbance_scale", "payload")
                                               for kind in ("", "_ratio"))
    for name in written:
        height, width = matplotlib.image.imread(out / name).shape[:2]
        assert width <= MAX_WIDTH and height <= MAX_HEIGHT, (name, width, height)


def test_the_figure_panels_are_titled_in_words_with_units_and_one_legend_below(swept):
    from robust_pid_control.sweep.plots import law_figure, ratio_figure
    from robust_pid_control.sweep.report import sweep_report
    from robust_pid_control.sweep.store import load_manifest

    out, _ = swept
    report = sweep_report(out / "results.parquet", load_manifest(out))
    for draw in (law_figure, ratio_figure):
        figure = draw(report, "payload", "small")
        assert len(figure.axes) == len(HEADLINE) * 2 and len(figure.legends) == 1
        for ax in figure.axes:
            assert "/" not in ax.get_title() and "_" not in ax.get_title()
            assert re.search(r"\[.+\]", ax.get_ylabel()) and ax.get_legend() is None
        assert figure.axes[-1].get_xlabel().startswith("payload [kg]")
        FigureCanvasAgg(figure).draw()
        legend = figure.legends[0].get_window_extent()
        assert legend.x0 >= 0 and legend.x1 <= figure.bbox.width  # the pairs' long labels fit across
