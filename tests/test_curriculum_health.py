"""The report's checks for a curriculum that misbehaves, by hand."""

import math

import numpy as np
import pytest

from sb3_meta.experiments.curriculum_health import health_markdown, run_health

BOX = (np.array([0.0]), np.array([3.0]))


def _progress(accuracy: float, returns: list[float]) -> list[dict[str, str]]:
    return [
        {"curriculum/discriminator_accuracy": str(accuracy), "rollout/post_adaptation_return": str(value)} for value in returns
    ]


def test_boundary_share_spread_and_accuracy_by_hand():
    # The first half (iterations 0, 1) is left out. Iterations 2, 3: 3 of 4 proposals on the bounds 0 and 3; unit-box
    # spreads std(1, 0.5) = 0.25 and std(1, 0) = 0.5, median 0.375.
    proposals = [np.array([[1.0], [2.0]]), np.array([[0.5], [0.5]]), np.array([[3.0], [1.5]]), np.array([[3.0], [0.0]])]
    health = run_health(proposals, _progress(0.6, [1.0] * 12), BOX)
    assert health["iterations"] == 4
    assert health["at_bound"] == pytest.approx(0.75)
    assert health["spread"] == pytest.approx(0.375)
    assert health["discriminator_accuracy"] == pytest.approx(0.6)
    assert (health["non_finite"], health["verdict"]) == (0, "healthy")


def test_collapse_saturation_and_non_finite_returns_are_flagged():
    proposals = [np.array([[1.0], [1.0]])] * 4
    health = run_health(proposals, _progress(0.97, [1.0, float("nan"), 2.0]), BOX)
    assert health["spread"] == 0.0 and health["at_bound"] == 0.0
    assert health["non_finite"] == 1
    assert health["verdict"] == "collapsed, saturated, non-finite returns"


def test_only_the_last_10_iterations_count_for_the_discriminator():
    rows = _progress(0.99, [0.0] * 5) + _progress(0.5, [0.0] * 10)
    assert run_health([np.array([[1.0], [2.0]])] * 2, rows, BOX)["discriminator_accuracy"] == pytest.approx(0.5)


def test_a_run_without_box_or_discriminator_says_so_with_dashes():
    health = run_health([np.array([[1.0], [2.0]])] * 2, [{"rollout/post_adaptation_return": "1.0"}], None)
    assert math.isnan(health["at_bound"]) and math.isnan(health["spread"]) and math.isnan(health["discriminator_accuracy"])
    assert health["verdict"] == "healthy"
    table = health_markdown([{"distribution": "d", "sampler": "s", "seed": 0, **health}])
    assert table.splitlines()[-1] == "| d | s | 0 | 2 | - | - | - | 0 | healthy |"
