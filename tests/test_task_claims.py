"""Claims judged on each seed's per-task results, learning curves and correlations (the interval rule)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from sb3_meta.common.results import AdaptationResults
from sb3_meta.experiments.aggregate import Cell
from sb3_meta.experiments.config import ConfigError
from sb3_meta.experiments.report_config import check_report_config
from sb3_meta.experiments.task_claims import correlation_interval, curve_slopes, judge_task_claims

SPEEDS = np.arange(0.0, 5.01, 1.0)[:, None]


def _result(post, pre=None, tasks=SPEEDS, box=(0.0, 3.0)) -> AdaptationResults:
    post = np.asarray(post, dtype=np.float64)
    pre = post - 1.0 if pre is None else np.asarray(pre, dtype=np.float64)
    inside = (tasks[:, 0] >= box[0]) & (tasks[:, 0] <= box[1])
    return AdaptationResults(tasks, pre, np.ones_like(pre), post, np.ones_like(post), inside)


def _cell(distribution, sampler, posts, run_dirs=None, **kwargs) -> Cell:
    results = [_result(post, **kwargs) for post in posts]
    dirs = run_dirs or [pathlib.Path(f"/nonexistent/{i}") for i in range(len(posts))]
    return Cell(distribution, sampler, list(range(len(posts))), results, dirs, [])


def _judge(claim, cells):
    return judge_task_claims([{"claim": "c", **claim}], cells)[0]


BASE = np.array([50.0, 20.0, -10.0, -40.0, -70.0, -100.0])
NOISE = np.array([-1.0, 0.5, 0.0, 1.0, -0.5])  # five seeds


def test_no_difference_needs_the_interval_inside_the_margin():
    uniform = _cell("v", "uniform", [BASE + n for n in NOISE])
    close = _cell("v", "meta-adr", [BASE + 0.2 + n for n in NOISE])
    far = _cell("v", "meta-adr", [BASE + 30 + n for n in NOISE])
    claim = {"kind": "no_difference", "sampler": "meta-adr", "baseline": "uniform", "margin": 5.0}
    assert _judge(claim, [uniform, close])["verdict"] == "reproduced (equivalent)"
    assert _judge(claim, [uniform, far])["verdict"] == "not reproduced (they differ)"
    wide = _cell("v", "meta-adr", [BASE + 10 * n for n in NOISE])  # centred on zero, wider than the margin
    assert _judge(claim, [uniform, wide])["verdict"].startswith("not significant")
    two_seeds = _judge(claim, [_cell("v", "uniform", [BASE, BASE]), _cell("v", "meta-adr", [BASE, BASE])])
    assert "too few seeds" in two_seeds["measured"] and two_seeds["verdict"] == "needs 3 seeds or more a side"


def test_distributions_differ_on_their_shared_tasks():
    narrow = _cell("v0-3", "uniform", [BASE + n for n in NOISE])
    wide = _cell("v0-5", "uniform", [BASE - 20 + n for n in NOISE])
    verdict = _judge({"kind": "distributions_differ", "distributions": ["v0-3", "v0-5"]}, [narrow, wide])
    assert verdict["verdict"] == "reproduced" and "20.00" in verdict["measured"]


def test_best_near_and_its_out_of_distribution_variant():
    cell = _cell("v0-3", "uniform", [BASE + n for n in NOISE])
    assert _judge({"kind": "best_near", "near": 0.0, "within": 1.0}, [cell])["verdict"] == "reproduced"
    flipped = _cell("v0-3", "uniform", [BASE[::-1] + n for n in NOISE])
    assert _judge({"kind": "best_near", "near": 0.0, "within": 1.0}, [flipped])["verdict"] == "not reproduced"
    # Every task near 0 is inside [0, 3]: nothing out of distribution to compare.
    ood = _judge({"kind": "best_near", "near": 0.0, "within": 1.0, "out_of_distribution": True}, [cell])
    assert ood["verdict"].startswith("not testable")


def test_trend_reads_each_seeds_learning_curves(tmp_path):
    dirs = []
    for seed in range(3):
        run_dir = tmp_path / f"seed{seed}"
        run_dir.mkdir()
        lines = ["iteration,task_0,pre_mean,pre_std,post_mean,post_std"]
        for iteration in (0, 10, 20, 30):
            lines.append(f"{iteration},0.0,0,0,{iteration * (1 + 0.1 * seed)},0")  # rises
            lines.append(f"{iteration},4.0,0,0,{(-1) ** (iteration // 10 + seed) * 3.0},0")  # flat, noisy
        (run_dir / "learning_curves.csv").write_text("\n".join(lines) + "\n")
        dirs.append(run_dir)
    assert curve_slopes(dirs[0])[(0.0,)] == pytest.approx(100.0)
    cell = _cell("v0-3", "uniform", [BASE] * 3, run_dirs=dirs)
    claim = {"kind": "trend", "rising": [[0.0]], "not_rising": [[4.0]]}
    assert _judge(claim, [cell])["verdict"] == "reproduced"
    assert _judge({**claim, "rising": [[4.0]], "not_rising": [[0.0]]}, [cell])["verdict"] == "not reproduced"


def test_lower_spread_uses_the_variance_ratio_interval():
    steady = _cell("v0-5", "meta-adr", [BASE + 0.1 * n for n in NOISE])
    noisy = _cell("v0-5", "uniform", [BASE + 10 * n for n in NOISE])
    claim = {"kind": "lower_spread", "sampler": "meta-adr", "baseline": "uniform"}
    assert _judge(claim, [steady, noisy])["verdict"] == "reproduced"
    assert _judge({**claim, "sampler": "uniform", "baseline": "meta-adr"}, [steady, noisy])["verdict"] == "not reproduced"


def test_mirrored_ranges_pair_theta_with_two_pi_minus_theta():
    headings = np.radians(np.arange(0, 360, 30.0))[:, None]
    returns = np.cos(headings[:, 0]) * 10
    upper = _cell("deg0-180", "uniform", [returns + 5, returns + 6], tasks=headings, box=(0, np.pi))
    # The mirror image of upper: return on 2 pi - theta equals upper's on theta, less 5.
    mirrored = np.array([returns[(12 - i) % 12] for i in range(12)])
    lower = _cell("deg180-360", "uniform", [mirrored, mirrored + 1], tasks=headings, box=(np.pi, 2 * np.pi))
    verdict = _judge({"kind": "mirrored_differ", "distributions": ["deg0-180", "deg180-360"]}, [upper, lower])
    assert verdict["verdict"] == "reproduced" and "24 seed x heading pairs = 5.00" in verdict["measured"]


def test_worst_task_pools_seeds_and_distributions():
    cells = []
    for distribution in ("a", "b", "c"):
        cells.append(_cell(distribution, "meta-adr", [BASE + 20 + n for n in NOISE[:2]]))
        cells.append(_cell(distribution, "uniform", [BASE + n for n in NOISE[:2]]))
    verdict = _judge({"kind": "worst_task_better", "sampler": "meta-adr", "baseline": "uniform"}, cells)
    assert verdict["verdict"] == "reproduced" and "(6 vs 6)" in verdict["measured"]


def test_correlation_and_its_bootstrap_interval():
    rng = np.random.default_rng(0)
    cells = []
    for sampler in ("uniform", "meta-adr"):
        posts = [rng.normal(0, 10, 6) for _ in range(5)]
        pres = [post - (0.5 * post + rng.normal(0, 1, 6)) for post in posts]  # gain = 0.5 post + noise
        cells.append(Cell("d", sampler, list(range(5)), [_result(p, pre=q) for p, q in zip(posts, pres)], [], []))
    verdict = _judge({"kind": "correlation"}, cells)
    assert verdict["verdict"] == "reproduced" and "not significant" in verdict["measured"]
    x = np.arange(10.0)
    interval = correlation_interval(x, -x)
    assert interval.estimate == pytest.approx(-1.0) and interval.high <= -0.99


def test_two_seeds_say_they_are_too_few_rather_than_not_reproduced():
    cell = _cell("v0-3", "uniform", [BASE, BASE + 1])
    assert _judge({"kind": "best_near", "near": 0.0, "within": 1.0}, [cell])["verdict"] == "needs 3 seeds or more"


def test_unfinished_cells_are_not_run_yet():
    empty = Cell("v", "uniform", [], [], [], ["v/uniform/seed0"])
    verdict = _judge({"kind": "no_difference", "sampler": "meta-adr", "baseline": "uniform", "margin": 1.0}, [empty])
    assert verdict["verdict"] == "not run yet"


@pytest.mark.parametrize(
    ("claim", "message"),
    [
        ({"kind": "no_difference", "sampler": "a", "baseline": "b"}, "needs 'margin'"),
        ({"kind": "no_difference", "sampler": "a", "baseline": "b", "margin": -1}, "margin"),
        ({"kind": "mirrored_differ", "distributions": ["a"]}, "compares two"),
        ({"kind": "trend"}, "needs 'rising'"),
    ],
)
def test_bad_task_claims_are_named(claim, message):
    with pytest.raises(ConfigError, match=message):
        check_report_config({"claims": [{"claim": "c", **claim}]}, "x.yaml", ["a"], None)
