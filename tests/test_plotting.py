"""Figures, merging across seeds and the evaluation callback (issue 4)."""

import numpy as np
import pytest
from gymnasium import spaces

from sb3_meta import AdaptationResults, MetaEvalCallback, evaluate_adaptation, merge_results, task_grid
from sb3_meta.cli import main
from sb3_meta.common.plotting import plot_negative_adaptation, plot_task_curve, plot_task_heatmap, plot_task_learning_curves
from tests.conftest import CaptureLogger, cli_train_args, small_env


def _results(tasks, post, pre=None, box=((-0.5, -0.5), (0.5, 0.5)), seed=0):
    post = np.asarray(post, dtype=np.float64)
    pre = np.zeros_like(post) if pre is None else np.asarray(pre, dtype=np.float64)
    inside = np.all((tasks >= np.array(box[0])) & (tasks <= np.array(box[1])), axis=1)
    return AdaptationResults(
        tasks,
        pre,
        np.ones_like(pre),
        post,
        np.ones_like(post),
        inside,
        info={"seed": seed, "training_box": [list(box[0]), list(box[1])]},
    )


def test_merge_results_mean_std_and_converged_count():
    tasks = task_grid(-1.0, 1.0, 1.0)
    first = _results(tasks, np.full(9, -10.0), pre=np.full(9, -30.0), seed=0)
    second = _results(tasks, np.full(9, -20.0), pre=np.full(9, -40.0), seed=1)
    with pytest.warns(DeprecationWarning, match="CONVERGED_DEFINITION"):
        merged = merge_results([first, second], converged_threshold=-15.0)
    np.testing.assert_allclose(merged.post_mean, -15.0)
    np.testing.assert_allclose(merged.post_std, 5.0)
    np.testing.assert_allclose(merged.pre_mean, -35.0)
    np.testing.assert_allclose(merged.adaptation_gain, 20.0)
    assert merged.info["n_seeds"] == 2 and merged.info["n_converged"] == 1 and merged.info["converged"] == [True, False]
    with pytest.raises(ValueError, match="same tasks"):
        merge_results([first, _results(task_grid(-2.0, 2.0, 2.0), np.zeros(9))])
    with pytest.raises(ValueError, match="at least one"):
        merge_results([])


def test_heatmap_panels_box_and_files(tmp_path):
    tasks = task_grid(-2.0, 2.0, 0.5)
    result = _results(tasks, -np.linalg.norm(tasks, axis=1))
    figure = plot_task_heatmap(result, path=tmp_path / "one.png")
    assert len(figure.axes) == 2 and (tmp_path / "one.png").stat().st_size > 0  # panel + colour bar
    assert len(figure.axes[0].patches) == 1  # the red training box
    image = figure.axes[0].images[0].get_array()
    assert image.shape == (9, 9) and image[4, 4] == 0.0 and image[0, 0] == pytest.approx(-np.hypot(2, 2))
    grid = [[result, result, result], [result, result, result]]  # seeds x distributions
    figure = plot_task_heatmap(grid, titles=[["a", "b", "c"], ["d", "e", "f"]], path=tmp_path / "grid.pdf")
    assert len(figure.axes) == 6 + 1 and (tmp_path / "grid.pdf").exists()
    clipped = plot_task_heatmap(result, vmin=-1.0)
    assert clipped.axes[0].images[0].get_clim() == (-1.0, 0.0)
    with pytest.raises(ValueError, match="vmin <= vmax"):
        plot_task_heatmap(result, vmin=1.0)
    with pytest.raises(ValueError, match="2D tasks"):
        plot_task_heatmap(_results(np.zeros((3, 1)), np.zeros(3), box=((0,), (1,))))
    with pytest.raises(ValueError, match=".png"):
        plot_task_heatmap(result, path=tmp_path / "figure.txt")


@pytest.mark.parametrize(
    "names",
    [
        ["Navigation2D-v0-meta-adr-seed0-20261224-044500", "Navigation2D-v0-uniform-seed0-20261224-044512"],
        ["HALFCHEETAHVELOCITY_META_ADR_SEED0_20261224_044500"] * 3,  # no break, the widest letters
        ["uniform\nNavigation2D-v0-meta-adr-seed0-20261224-044500, 5 seeds"] * 2,  # a report's title of two lines
    ],
)
def test_heatmap_titles_of_run_folders_do_not_overlap(names):
    tasks = task_grid(-1.0, 1.0, 0.5)
    result = _results(tasks, -np.linalg.norm(tasks, axis=1))
    figure = plot_task_heatmap([result] * len(names), titles=names)
    figure.draw_without_rendering()
    boxes = [panel.title.get_window_extent() for panel in figure.axes[: len(names)]]
    assert not any(left.overlaps(right) for left, right in zip(boxes, boxes[1:]))
    assert all(box.x0 >= 0 and box.x1 <= figure.bbox.x1 for box in boxes)  # and stay inside the figure
    # Every character stays, in the same order: only line breaks are added.
    assert [panel.get_title().replace("\n", "") for panel in figure.axes[: len(names)]] == [
        name.replace("\n", "") for name in names
    ]


def test_curve_negative_adaptation_and_learning_curves(tmp_path):
    tasks = np.linspace(0.0, 3.0, 13)[:, None]
    result = _results(tasks, -np.abs(tasks[:, 0] - 1.0), pre=-1.0 + 0.5 * np.sin(3 * tasks[:, 0]), box=((0.0,), (2.0,)))
    figure = plot_task_curve([result, result], labels=["uniform", "meta-adr"], path=tmp_path / "curve.png")
    assert len(figure.axes) == 1 and len(figure.axes[0].lines) == 4 and (tmp_path / "curve.png").exists()
    figure = plot_negative_adaptation(result, path=tmp_path / "neg.png")
    r = np.corrcoef(result.adaptation_gain, result.post_mean)[0, 1]
    assert 0.0 < abs(r) < 0.999 and f"r = {r:.2f}" in figure.axes[0].get_title()
    assert len(figure.axes[0].lines) == 2  # the zero-gain line and the fitted line
    figure = plot_negative_adaptation([result, result], labels=["a", "b"])
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert len(figure.axes[0].collections) == 2 and legend == ["a", "b"]
    with pytest.raises(ValueError, match="one per result"):
        plot_negative_adaptation([result, result], labels=["a"])
    figure = plot_task_learning_curves([0, 10, 20], np.random.default_rng(0).normal(size=(3, 4)), np.zeros((4, 2)))
    assert len(figure.axes[0].lines) == 4
    with pytest.raises(ValueError, match="n_evaluations"):
        plot_task_learning_curves([0, 10], np.zeros((3, 4)), np.zeros((4, 2)))


def test_negative_adaptation_is_post_minus_pre(model):
    result = evaluate_adaptation(model, small_env(), task_grid(-0.5, 0.5, 0.5), n_episodes=3, seed=0)
    np.testing.assert_allclose(result.negative_adaptation, result.post_mean - result.pre_mean)
    assert result.summary().keys() >= {"all/post_mean", "in/post_mean", "in/adaptation_gain"}


def test_meta_eval_callback_logs_and_keeps_curves(tmp_path, model):
    tasks = task_grid(-0.5, 0.5, 0.5)
    callback = MetaEvalCallback(
        small_env(), tasks, eval_freq=100, n_episodes=2, log_path=tmp_path, best_model_save_path=tmp_path, verbose=0
    )
    capture = CaptureLogger()
    model.set_logger(capture)
    model.learn(400, callback=callback)
    assert len(callback.timesteps) >= 2 and np.array(callback.post_returns).shape == (len(callback.timesteps), 9)
    saved = np.load(tmp_path / "evaluations.npz")
    np.testing.assert_array_equal(saved["timesteps"], callback.timesteps)
    assert (tmp_path / "best_model.zip").exists()
    logged = [dump for dump in capture.dumped if "eval/post_adaptation_return" in dump]
    assert len(logged) == len(callback.timesteps)
    assert logged[-1]["eval/post_adaptation_return"] == pytest.approx(callback.post_returns[-1].mean())
    with pytest.raises(ValueError, match="shape"):
        MetaEvalCallback(small_env(), np.zeros((2, 3)))


def test_evaluate_and_plot_commands(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(cli_train_args(run, iterations=1)) == 0
    assert main(["evaluate", str(run), "--grid", "-2:2:0.5", "--episodes", "2"]) == 0
    assert (run / "evaluation_heatmap.png").exists()
    for kind in ("heatmap", "negative-adaptation"):
        output = tmp_path / f"{kind}.png"
        assert (
            main(["plot", str(run / "evaluation.json"), str(run / "evaluation.csv"), "--kind", kind, "--output", str(output)])
            == 0
        )
        assert output.exists()
    assert main(["plot", str(tmp_path / "missing.csv")]) == 2
    assert "No results file" in capsys.readouterr().err


def test_plot_kinds_accept_a_box_space():
    tasks = task_grid(-1.0, 1.0, 1.0)
    figure = plot_task_heatmap(_results(tasks, np.zeros(9)), task_box=spaces.Box(-0.2, 0.2, (2,)))
    np.testing.assert_allclose(figure.axes[0].patches[0].get_xy(), (-0.2, -0.2))
