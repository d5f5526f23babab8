"""The paper's MuJoCo figures and Humanoid tables, on synthetic cells and learning curves."""

import pathlib
import re

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from sb3_meta.common.results import AdaptationResults, task_grid
from sb3_meta.common.statistics import mean_interval
from sb3_meta.experiments.aggregate import Cell, negative_adaptation_points
from sb3_meta.experiments.paper_figures import (
    PAPER_HUMANOID,
    heading_index,
    humanoid_table,
    load_learning_curves,
    plot_goal_heatmaps,
    plot_negative_adaptation,
    plot_return_by_task,
    plot_task_learning_curves,
)

PAPER = pathlib.Path(__file__).resolve().parents[2] / "shared" / "paper" / "curriculum-meta-rl.tex.txt"
#: the sweep's Humanoid evaluation tasks: every 30 degrees, in radians rounded as in paper-mujoco.yaml
HEADINGS = np.array([[round(np.radians(d), 6)] for d in range(0, 360, 30)])


def _result(tasks, post, pre=None, box=None, seed=0):
    tasks = np.asarray(tasks, dtype=np.float64)
    post = np.asarray(post, dtype=np.float64)
    pre = post - 1.0 if pre is None else np.asarray(pre, dtype=np.float64)
    low, high = box if box is not None else (tasks.min(axis=0), tasks.max(axis=0))
    inside = np.all((tasks >= np.asarray(low)) & (tasks <= np.asarray(high)), axis=1)
    info = {"seed": seed} if box is None else {"seed": seed, "training_box": [list(low), list(high)]}
    return AdaptationResults(tasks, pre, np.ones_like(pre), post, np.ones_like(post), inside, info=info)


def _cell(distribution, sampler, results):
    return Cell(distribution, sampler, list(range(len(results))), results, [], [])


def _bands(ax: Axes) -> int:
    return sum(isinstance(c, PolyCollection) for c in ax.collections)


def _is_png(path: pathlib.Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_return_by_task_band_only_with_an_interval_and_training_bars(tmp_path):
    speeds = np.arange(0.0, 5.01, 0.5)[:, None]
    three = [_result(speeds, -np.abs(speeds[:, 0] - 1.5) * (1 + k), box=((0.0,), (3.0,)), seed=k) for k in range(3)]
    # No training box stored: the in-distribution tasks give the range.
    one = [_result(speeds, -speeds[:, 0], box=None)]
    one[0].in_distribution = speeds[:, 0] <= 2.0
    two = [_result(speeds, -speeds[:, 0] * (1 + k), box=((0.0,), (5.0,))) for k in range(2)]
    cells = [_cell("antvel-v0-3", "uniform", three), _cell("antvel-v0-5", "meta-adr", one), _cell("antvel-v0-5", "x", [])]
    cells.append(_cell("antvel-v0-5", "uniform", two))
    figure = Figure()
    path = plot_return_by_task(cells, tmp_path / "by_task.png", title="Ant-Velocity", figure=figure)
    assert path == tmp_path / "by_task.png" and _is_png(path)
    (ax,) = figure.axes
    assert _bands(ax) == 1  # only the 3-seed cell: one and two seeds have no 95% interval
    means, bars = ax.lines[0::2], ax.lines[1::2]
    assert [line.get_label() for line in means] == [
        "antvel-v0-3 / uniform (3 seeds)",
        "antvel-v0-5 / meta-adr (1 seed)",
        "antvel-v0-5 / uniform (2 seeds)",
    ]
    np.testing.assert_allclose(means[0].get_ydata(), np.mean([r.post_mean for r in three], axis=0))
    np.testing.assert_allclose(means[1].get_ydata(), -speeds[:, 0])
    assert [tuple(bar.get_xdata()) for bar in bars] == [(0.0, 3.0), (0.0, 2.0), (0.0, 5.0)]
    assert all(bar.get_color() == line.get_color() for bar, line in zip(bars, means))
    band = ax.collections[0].get_paths()[0].vertices
    expected = mean_interval([r.post_mean[0] for r in three])
    at_first_task = band[np.isclose(band[:, 0], speeds[0, 0]), 1]
    assert np.isclose(at_first_task, expected.low).any() and np.isclose(at_first_task, expected.high).any()
    with pytest.raises(ValueError, match="finished runs"):
        plot_return_by_task([cells[2]], tmp_path / "none.png")
    with pytest.raises(ValueError, match="different tasks"):
        plot_return_by_task([_cell("a", "b", [three[0], _result(speeds + 1, speeds[:, 0])])], tmp_path / "bad.png")


def _write_curves(run_dir: pathlib.Path, iterations, speeds, offset=0.0, cut=False) -> None:
    run_dir.mkdir(parents=True)
    lines = ["iteration,task_0,pre_mean,pre_std,post_mean,post_std"]
    for iteration in iterations:
        lines += [f"{iteration},{speed},0.0,1.0,{iteration - 10 * speed + offset},1.0" for speed in speeds]
    if cut:
        lines.append(f"{iterations[-1] + 10},{speeds[0]},0.0,1.0")  # a row still being written
    (run_dir / "learning_curves.csv").write_text("\n".join(lines) + "\n")


def test_load_learning_curves(tmp_path):
    _write_curves(tmp_path / "seed0", [0, 10, 20], [0.0, 3.0], cut=True)
    curves = load_learning_curves(tmp_path / "seed0")
    assert list(curves) == [0.0, 3.0]
    iterations, post = curves[3.0]
    np.testing.assert_array_equal(iterations, [0, 10, 20])  # the cut row is left out
    np.testing.assert_allclose(post, [-30.0, -20.0, -10.0])
    assert load_learning_curves(tmp_path / "no-such-run") == {}


def test_task_learning_curves_panels_bands_and_common_iterations(tmp_path):
    speeds = [0.0, 1.0, 2.0]
    for k, last in enumerate((40, 40, 20)):  # the third seed is still training
        _write_curves(tmp_path / f"a{k}", list(range(0, last + 1, 10)), speeds, offset=k)
    _write_curves(tmp_path / "b0", [0, 10, 20, 30], speeds)
    curves = {
        "antvel-v0-3 / uniform": [load_learning_curves(tmp_path / f"a{k}") for k in range(3)],
        "antvel-v0-3 / meta-adr": [load_learning_curves(tmp_path / "b0"), load_learning_curves(tmp_path / "none")],
        "antvel-v0-5 / uniform": [],
    }
    figure = Figure()
    path = plot_task_learning_curves(curves, tmp_path / "curves.png", figure=figure)
    assert _is_png(path)
    panels = [ax for ax in figure.axes if ax.get_label() != "<colorbar>"]
    assert [ax.get_title() for ax in panels] == ["antvel-v0-3 / uniform (3 seeds)", "antvel-v0-3 / meta-adr (1 seed)"]
    three, one = panels
    assert _bands(three) == len(speeds) and _bands(one) == 0 and len(one.lines) == len(speeds)
    np.testing.assert_array_equal(three.lines[0].get_xdata(), [0, 10, 20])  # iterations all seeds reached
    np.testing.assert_allclose(three.lines[1].get_ydata(), np.array([0, 10, 20]) - 10.0 + 1.0)  # mean offset of 0, 1, 2
    assert three.lines[0].get_color() != three.lines[2].get_color()  # coloured by speed
    with pytest.raises(ValueError, match="learning curves"):
        plot_task_learning_curves({"a": [{}]}, tmp_path / "none.png")


def test_negative_adaptation_points_fit_and_stats(tmp_path):
    tasks = HEADINGS
    post = np.linspace(0.0, 110.0, 12)
    uniform = [_result(tasks, post + k, pre=post / 2, seed=k) for k in range(2)]
    adr = [_result(tasks, post, pre=post + 5.0)]
    cells = [_cell("d1", "uniform", uniform), _cell("d2", "uniform", uniform[:1]), _cell("d1", "meta-adr", adr)]
    cells.append(_cell("d2", "meta-adr", []))
    points = negative_adaptation_points(cells)
    assert set(points) == {"uniform", "meta-adr"} and points["uniform"][0].shape == (36,)
    np.testing.assert_allclose(points["meta-adr"][1], -5.0)
    points["none"] = (np.empty(0), np.empty(0))
    figure = Figure()
    path = plot_negative_adaptation(
        points, tmp_path / "negative.png", stats={"uniform": "r = 0.62 [0.41, 0.78]"}, figure=figure
    )
    assert _is_png(path)
    assert [ax.get_title() for ax in figure.axes] == ["uniform: r = 0.62 [0.41, 0.78]", "meta-adr"]
    slope, intercept = np.polyfit(*points["uniform"], 1)
    fit = figure.axes[0].lines[-1]
    np.testing.assert_allclose(fit.get_ydata(), slope * fit.get_xdata() + intercept)
    np.testing.assert_allclose(figure.axes[1].lines[-1].get_ydata(), -5.0, atol=1e-9)
    offsets = figure.axes[0].collections[0].get_offsets()
    np.testing.assert_allclose(offsets[:, 0], points["uniform"][0])


def test_goal_heatmaps_rows_per_sampler_pre_and_post(tmp_path):
    goals = task_grid(-2.0, 2.0, 1.0)
    distance = np.linalg.norm(goals, axis=1)
    box = ((-1.0, -1.0), (1.0, 1.0))
    uniform = [_result(goals, -distance * (1 + k), pre=-distance * 2, box=box, seed=k) for k in range(2)]
    adr = [_result(goals, -distance, pre=-distance - 1.0, box=box)]
    cells = [_cell("antnav-pm3", "uniform", uniform), _cell("antnav-pm3", "meta-adr", adr), _cell("antnav-pm3", "x", [])]
    figure = Figure()
    path = plot_goal_heatmaps(cells, tmp_path / "goals.png", figure=figure)
    assert _is_png(path)
    panels = [ax for ax in figure.axes if ax.images]
    assert len(panels) == 4 and panels[0].get_title().startswith("antnav-pm3 / uniform\npre-adaptation")
    assert {ax.images[0].get_clim() for ax in panels} == {(-2 * distance.max(), 0.0)}  # one colour scale
    post = panels[1].images[0].get_array()
    assert post[2, 2] == 0.0 and post[0, 0] == pytest.approx(-1.5 * np.hypot(2, 2))  # mean over the two seeds
    assert all(len(ax.patches) == 1 for ax in panels)  # the training box


def test_heading_index_matches_within_tolerance():
    assert heading_index(HEADINGS, 30) == 1 and heading_index(HEADINGS, 330) == 11 and heading_index(HEADINGS, 300) == 10
    assert heading_index(HEADINGS, 45) is None and heading_index(HEADINGS, 31, tolerance_deg=2.0) == 1
    assert heading_index(np.array([[3.141593], [6.283185]]), 0) == 1  # 360 degrees is heading 0


def test_humanoid_table_numbers_and_paper_columns():
    # The post-adaptation return of each task is its heading in degrees, plus an offset per seed.
    deg0_180 = [_result(HEADINGS, np.arange(0.0, 360.0, 30.0) + k, seed=k) for k in (0, 1, 5)]
    cells = [
        _cell("humanoid-deg0-180", "uniform", deg0_180),
        _cell("humanoid-deg0-180", "meta-adr", deg0_180[:1]),
        _cell("humanoid-deg0-360", "uniform", deg0_180[:2]),
        _cell("humanoid-deg180-360", "uniform", []),
        _cell("humanoid-deg90-270", "uniform", deg0_180[:1]),
    ]
    rows, markdown = humanoid_table(cells)
    assert [(row["range"], row["sampler"]) for row in rows] == [
        ("0 - 180", "uniform"),
        ("0 - 180", "meta-adr"),
        ("0 - 360", "uniform"),
        ("humanoid-deg90-270", "uniform"),
    ]
    interval = mean_interval([300.0, 301.0, 305.0])
    assert rows[0]["300 deg"] == f"{302.0:.2f} [{interval.low:.2f}, {interval.high:.2f}]"
    assert rows[0]["30 deg paper"] == "221.4 ± 91.66" and rows[0]["300 deg paper"] == "89.49 ± 31"
    assert rows[1]["0 deg"] == "0.00 (1 seed)" and rows[1]["0 deg paper"] == "-"
    assert rows[2]["330 deg"] == "330.50 (2 seeds)" and rows[2]["180 deg paper"] == "154.1 ± 121.6"
    assert all(value == "-" for key, value in rows[3].items() if key.endswith("paper"))
    assert markdown.splitlines()[0].startswith("| p(τ) | sampler | seeds | θ=0 | θ=0 (paper) | θ=30 |")
    assert "| 0 - 180 | uniform | 3 | 2.00 [" in markdown
    rows, _ = humanoid_table(cells[:1], headings_deg=(45,))
    assert rows[0]["45 deg"] == "-"


def _tex_table(text: str, label: str) -> dict[str, dict[int, tuple[float, float]]]:
    """:return: range label -> {heading: (mean, spread)} of one of the paper's Humanoid tables."""
    body = text[: text.index(f"\\label{{{label}}}")]
    body = body[body.rindex("\\begin{tabular}") : body.rindex("\\end{tabular}")]
    lines = [line for line in body.splitlines() if "&" in line]
    headings = [int(h) for h in re.findall(r"\\theta=(\d+)", lines[0])]
    table = {}
    for line in lines[1:]:
        name = re.search(r"\\multicolumn\{1\}\{c\|\}\{(?:\\textit\{)?([^}]*)\}", line).group(1)
        numbers = re.findall(r"([\d.]+)\$\\pm\$([\d.]+)", line)
        table[name] = {h: (float(m), float(s)) for h, (m, s) in zip(headings, numbers)}
    return table


def test_paper_numbers_transcribed_exactly():
    assert PAPER_HUMANOID[("0 - 180", "uniform")][30] == (221.4, 91.66)  # Table 1, row 0 - 180, theta = 30
    if not PAPER.exists():
        pytest.skip(f"the paper's text is not at {PAPER}")
    text = PAPER.read_text()
    transcribed: dict[str, dict[int, tuple[float, float]]] = {}
    for label in ("table:humanoid-evals1", "table:humanoid-evals2"):
        for name, columns in _tex_table(text, label).items():
            transcribed.setdefault(name, {}).update(columns)
    assert transcribed == {name: columns for (name, _), columns in PAPER_HUMANOID.items()}


def test_the_paper_mujoco_report_from_finished_runs(tmp_path):
    """The whole report of the paper-mujoco sweep, on fake finished runs of every cell (2-3 seeds each)."""
    import io
    import json

    from sb3_meta.experiments.report import write_report
    from sb3_meta.experiments.sweep_config import load_sweep_config

    sweep = load_sweep_config("paper-mujoco")
    rng = np.random.default_rng(0)
    for run in sweep.runs:
        if run.seed > 2:
            continue
        run_dir = tmp_path / run.relative_dir
        run_dir.mkdir(parents=True)
        config = run.config
        task_dim = 2 if "Navigation" in config.env else 1
        tasks = config.evaluation.task_array(task_dim)
        low, high = np.atleast_1d(config.env_kwargs["task_low"]), np.atleast_1d(config.env_kwargs["task_high"])
        post = rng.normal(-50, 10, len(tasks))
        result = AdaptationResults(
            tasks,
            post - rng.normal(1, 1, len(tasks)),
            np.ones(len(tasks)),
            post,
            np.ones(len(tasks)),
            np.all((tasks >= low) & (tasks <= high), axis=1),
        )
        result.save(run_dir / "evaluation.json")
        if config.learning_curves is not None:
            lines = ["iteration,task_0,pre_mean,pre_std,post_mean,post_std"]
            lines += [f"{i},{v:g},0,0,{rng.normal(i - 10 * v, 1)},0" for i in (0, 10, 20) for v in range(6)]
            (run_dir / "learning_curves.csv").write_text("\n".join(lines) + "\n")
        (run_dir / "summary.json").write_text(json.dumps({"iterations": config.iterations}))
    files = write_report(sweep, tmp_path, stream=io.StringIO())
    for name in (
        "antvel_return_by_speed.png",
        "antvel_convergence.png",
        "antnav_heatmaps.png",
        "humanoid_negative_adaptation.png",
        "humanoid_tables.md",
        "claims.md",
    ):
        assert name in files, name
    assert any(name.startswith("HumanoidDirection-v0/") for name in files)  # the standard figures per env family
    claims = (tmp_path / "report" / "claims.md").read_text()
    assert claims.count("\n") >= 12 and "not run yet" not in claims
    assert "(paper)" in (tmp_path / "report" / "humanoid_tables.md").read_text()
