"""Teacher tests: Meta-ADR's particles, fed a synthetic task score through the sampler's own interface, must find
its best region (fast versions of benchmarks/teacher.py)."""

import dataclasses

import numpy as np
import pytest

from sb3_meta import MetaADR, Uniform
from sb3_meta.samplers import teacher_benchmark as teacher

UPDATES = 150


def _final_error(sampler, scenario_name, seed=0, n_tasks=30):
    scenario = dataclasses.replace(teacher.SCENARIOS[scenario_name], updates=UPDATES)
    metrics = teacher.run_teacher(sampler, scenario, seed, n_tasks)
    return metrics, float(metrics["mean_error"][-10:].mean())


@pytest.mark.parametrize("scenario", ["bump-1d", "bump-2d"])
def test_default_particles_concentrate_on_the_bump_and_stay_distinct(scenario):
    metrics, error = _final_error(MetaADR(n_particles=6), scenario)
    assert error < 0.1
    assert metrics["inside"][-10:].mean() > 0.15  # uniform: about 0.2 in 1D, 0.03 in 2D
    assert metrics["particle_distance"][-10:].mean() > 0.02  # the particles do not collapse onto one point


@pytest.mark.parametrize("scenario", ["bump-1d", "bump-2d"])
def test_adr_defaults_and_uniform_do_not(scenario):
    # The same test as above fails for the ADR code's configuration: its particles barely move toward the bump.
    _, adr_error = _final_error(MetaADR.adr_defaults(n_particles=6), scenario)
    _, uniform_error = _final_error(Uniform(), scenario)
    assert adr_error > 0.1 and uniform_error > 0.2


def test_synthetic_score_reaches_the_sampler_unchanged():
    scenario = teacher.SCENARIOS["bump-2d"]
    sampler = MetaADR(n_particles=2, rollout_length=1)
    metrics = teacher.run_teacher(sampler, dataclasses.replace(scenario, updates=1), 0, 2)
    tasks = sampler.history[0]
    expected = scenario.score(tasks, 0, np.random.default_rng(0))
    # MetaADR's particles received exactly the synthetic scores of their proposals.
    np.testing.assert_allclose(sampler.svpg.state_rewards, expected, rtol=1e-6)
    assert metrics["mean_error"][0] == pytest.approx(np.linalg.norm(tasks.mean(0) - scenario.best(0)))
