"""analysis.figures: every run gets its figures, with the expected axes, written as readable PNGs."""

import matplotlib.image
import pytest

from robust_pid_control.analysis import figures
from robust_pid_control.analysis.run import load_run
from robust_pid_control.bag.export import write_simulation_bag
from robust_pid_control.cli.analyze import NAME, analyze
from robust_pid_control.cli.common import run_cli
from robust_pid_control.core.offline import experiment_parameters, run_offline

# {law: {figure: number of axes}} for the 2-joint arm
EXPECTED_AXES = {
    "robust_adaptive_pid_unknown": {"tracking": 4, "errors": 2, "torques": 2, "estimates": 3, "bound": 2,
                                    "lyapunov": 1},
    "adaptive_pd_known": {"tracking": 4, "errors": 2, "torques": 2, "estimates": 3, "lyapunov": 1},
    "pd_gravity": {"tracking": 4, "errors": 2, "torques": 2},
}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    directory = tmp_path_factory.mktemp("bags")
    result = {}
    for law in EXPECTED_AXES:
        parameters = experiment_parameters(law, duration_s=0.4)
        result[law] = write_simulation_bag(run_offline(parameters, warn=lambda _m: None), parameters, directory)
    return result


def _check_png(path):
    assert path.stat().st_size > 1000
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 100 and image.shape[1] > 100


@pytest.mark.parametrize("law", list(EXPECTED_AXES))
def test_each_run_gets_its_figures_with_the_expected_axes(bags, law, tmp_path):
    run = load_run(bags[law])
    produced = figures.run_figures(run)
    assert {name: len(figure.axes) for name, figure in produced.items()} == EXPECTED_AXES[law]
    for figure in produced.values():
        assert law in figure._suptitle.get_text()
        # one legend below the panels, none over a curve
        assert len(figure.legends) == 1 and figure.legends[0].get_texts()
        for ax in figure.axes:
            assert ax.get_ylabel() and "[" in ax.get_ylabel()
            assert ax.get_legend() is None
    for path in figures.save_figures(produced, tmp_path, law):
        _check_png(path)


def test_comparison_figures_overlay_every_run(bags):
    runs = [load_run(path) for path in bags.values()]
    produced = figures.comparison_figures(runs)
    # per link: the whole run and a zoom after the transient; one legend entry per run (the
    # paper arm's 2000 N·m limit is far off the torques' scale: named in the title, not drawn)
    assert {name: len(figure.axes) for name, figure in produced.items()} == {"errors": 4, "torques": 4}
    assert all(len(ax.lines) == len(runs) for figure in produced.values() for ax in figure.axes)
    assert all("±2000 N·m limit off scale" in ax.get_title() for ax in produced["torques"].axes)
    assert all(len(figure.legends) == 1 and len(figure.legends[0].get_texts()) == len(runs)
               for figure in produced.values())


def test_analyze_plots_writes_every_figure(bags, tmp_path, capsys):
    assert run_cli(NAME, analyze, [*map(str, bags.values()), "--plots", str(tmp_path)]) == 0
    names = sorted(path.name for path in tmp_path.glob("*.png"))
    expected = sorted([f"{law}_{figure}.png" for law, axes in EXPECTED_AXES.items() for figure in axes]
                      + ["comparison_errors.png", "comparison_torques.png"])
    assert names == expected
    for path in tmp_path.glob("*.png"):
        _check_png(path)
    assert "wrote 16 figures" in capsys.readouterr().err


def test_the_envelope_keeps_the_extremes_of_long_signals():
    import numpy as np

    t = np.arange(100_000) * 1e-3
    y = np.sin(t) + (np.arange(t.size) == 54_321) * 5.0
    t_small, y_small = figures.envelope(t, y, max_points=500)
    assert t_small.size <= 1000 + 2 * 200 and y_small.max() == y.max() and y_small.min() == y.min()


def test_epsilon_decays_on_a_log_axis_and_the_bound_estimate_on_a_linear_one(bags):
    bound, epsilon = figures.run_figures(load_run(bags["robust_adaptive_pid_unknown"]))["bound"].axes
    assert (bound.get_yscale(), epsilon.get_yscale()) == ("linear", "log")
    low, high = epsilon.get_ylim()
    assert high / low > 1e6  # ε(0) = 1 falls by orders of magnitude in 0.4 s (λ2 = 40): all of it in view


def test_a_legend_of_long_labels_wraps_into_rows_that_fit_the_figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from robust_pid_control.analysis.plotting import figure_legend

    figure = Figure(figsize=(9.2, 4.0), layout="constrained")
    ax = figure.subplots()
    for i in range(4):  # the sweep's pair labels are this long
        ax.plot([0, 1], [i, i], label=f"robust_adaptive_pid_unknown/adaptive_pd_unknown_{i}")
    figure_legend(figure)
    FigureCanvasAgg(figure).draw()
    legend = figure.legends[0].get_window_extent()
    assert len(figure.legends[0].get_texts()) == 4
    assert legend.x0 >= 0 and legend.x1 <= figure.bbox.width
