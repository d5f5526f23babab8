"""Teacher benchmark: does a task sampler find the tasks that score best, with no MAML involved?

Each scenario is a synthetic task score of known shape over the normalised task box ``[0, 1]^d``: a static bump
(1D, 2D, 3D, off-centre), a noisy bump, two bumps of different heights, and a bump that jumps every 100 updates
(a learner whose weak region moves); and ``frontier-2d``, a simulated student that can learn only next to what it
already masters (TeachMyAgent-style). A sampler gets it through its own interface: ``sample_tasks(n)``, then
``update(tasks, pre, post)`` with a one-step fake episode per task carrying its returns; for Meta-ADR a
:class:`SyntheticScore` stands in for the discriminator, so the proposals, their assignment to tasks, the rewards'
averaging and the SVPG step are the package's own code. Metrics per update, over the proposed tasks: the distance
of their mean to the best point, the mean distance of the proposals to it, the fraction within 0.1 of it
("inside"; for the student: the fraction on its learnable frontier), the proposals' spread (mean per-dimension std),
for particles their mean pairwise distance in the box, and for the student the share of its test set mastered. The
harness is :mod:`sb3_meta.samplers.teacher_benchmark`; this script runs it over samplers and seeds and prints the
table.

    python benchmarks/teacher.py [--seeds 0 1 2] [--samplers uniform adr default ...]
    python benchmarks/teacher.py --diagnose     # why the ADR defaults learn slowly: measurements and ablations
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from bench_utils import RESULTS, command_line, machine_line, make_parser, parse, print_table

from sb3_meta.common.statistics import MIN_VALUES_FOR_IQM, interquartile_mean, mean_interval, probability_of_improvement
from sb3_meta.samplers import ALPGMM, SVPG, BoundaryADR, MetaADR, PrioritizedTasks, Uniform
from sb3_meta.samplers.base import TaskSampler
from sb3_meta.samplers.svpg import stein_terms
from sb3_meta.samplers.teacher_benchmark import (
    INSIDE_RADIUS,
    SCENARIOS,
    FrontierScenario,
    Scenario,
    run_teacher,
    summarise,
)


def boundary_adr(scenario: Scenario | FrontierScenario) -> BoundaryADR:
    """BoundaryADR starts from the student's mastered region, or from the box's centre for a score: what a user who
    knows an easy task would do. Thresholds on the scores' [0, 1] scale."""
    if isinstance(scenario, FrontierScenario):
        return BoundaryADR(threshold_low=0.2, threshold_high=0.7, initial_task=list(scenario.start), buffer_size=5)
    return BoundaryADR(threshold_low=0.2, threshold_high=0.5, buffer_size=5)


#: name -> (description, factory(scenario) of an unbound sampler, tasks per update)
SAMPLERS: dict[str, tuple[str, Callable[[Scenario | FrontierScenario], TaskSampler], int]] = {
    "uniform": ("Uniform", lambda _: Uniform(), 30),
    "adr": ("MetaADR.adr_defaults(n_particles=6)", lambda _: MetaADR.adr_defaults(n_particles=6), 30),
    "default": ("MetaADR(n_particles=6), the new default", lambda _: MetaADR(n_particles=6), 30),
    "default-10x2": ("MetaADR() as in MAML: 10 particles, 20 tasks", lambda _: MetaADR(), 20),
    "alp-gmm": ("ALPGMM() (fit every 5 updates, AIC over 2-10 components)", lambda _: ALPGMM(), 30),
    "boundary-adr": ("BoundaryADR(0.2, 0.5 or 0.7, buffer_size=5) from an easy task", boundary_adr, 30),
    "prioritized": ("PrioritizedTasks() (score: gain)", lambda _: PrioritizedTasks(), 30),
    "adr-lr1e-2-t1": (
        "ADR defaults, svpg_lr 1e-2, temperature 1",
        lambda _: MetaADR.adr_defaults(n_particles=6, svpg_lr=1e-2, temperature=1.0),
        30,
    ),
    "step-0.05": ("default, max_step_length 0.05", lambda _: MetaADR(n_particles=6, max_step_length=0.05), 30),
    "temperature-1": ("default, temperature 1", lambda _: MetaADR(n_particles=6, temperature=1.0), 30),
    "critic-baseline": ("default, svpg_baseline 'critic'", lambda _: MetaADR(n_particles=6, svpg_baseline="critic"), 30),
    "continuous": ("default, action_type 'continuous'", lambda _: MetaADR(n_particles=6, action_type="continuous"), 30),
    "3-epochs": ("default, svpg_epochs 3", lambda _: MetaADR(n_particles=6, svpg_epochs=3), 30),
}
DEFAULT_SAMPLERS = ["uniform", "adr", "default", "default-10x2", "alp-gmm", "boundary-adr", "prioritized"]


def plot(curves: dict[str, dict[str, np.ndarray]], names: list[str], path: pathlib.Path) -> None:
    from matplotlib.figure import Figure

    shown = ["bump-2d", "bump-3d", "two-bumps-2d", "moving-2d", "frontier-2d"]
    figure = Figure(figsize=(16, 6.5))
    axes = figure.subplots(2, len(shown), squeeze=False)
    for column, scenario in enumerate(shown):
        for name in names:
            key = f"{scenario}/{name}"
            if key not in curves:
                continue
            metrics = ("mastered", "inside") if scenario == "frontier-2d" else ("mean_error", "inside")
            for row, metric in enumerate(metrics):
                axes[row, column].plot(curves[key][metric], label=name, lw=1.2)
        axes[0, column].set_title(scenario)
        axes[0, column].axhline(INSIDE_RADIUS, color="grey", ls=":", lw=1)
        axes[1, column].set_xlabel("update")
    axes[0, 0].set_ylabel("|mean proposal - best point|")
    axes[1, 0].set_ylabel(f"fraction of proposals within {INSIDE_RADIUS}")
    axes[0, -1].set_ylabel("share of the test set mastered")
    axes[1, -1].set_ylabel("fraction of tasks on the frontier")
    axes[0, -1].legend(fontsize=7)
    figure.suptitle("Teacher benchmark (mean over seeds; moving target jumps every 100 updates)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)


def benchmark(args: argparse.Namespace) -> None:
    rows, results, curves = [], {}, {}
    per_seed: dict[tuple[str, str], list[float]] = {}
    start = time.perf_counter()
    for scenario_name, scenario in SCENARIOS.items():
        for name in args.samplers:
            description, factory, n_tasks = SAMPLERS[name]
            runs = [run_teacher(factory(scenario), scenario, seed, n_tasks) for seed in args.seeds]
            summary = summarise(runs, scenario)
            results[f"{scenario_name}/{name}"] = summary
            curves[f"{scenario_name}/{name}"] = {
                k: np.mean([r[k] for r in runs], axis=0) for k in ("mean_error", "inside", "mastered")
            }
            moving = isinstance(scenario, Scenario) and scenario.moving
            at = "before jumps" if moving else f"at {scenario.updates}"
            recovery = (
                f"{summary['recovered']:.0%} in {summary['recovery_updates']:.0f}"
                if moving and not np.isnan(summary["recovery_updates"])
                else ("never" if moving else "-")
            )
            key = "mastered" if isinstance(scenario, FrontierScenario) else "inside"
            per_seed[(scenario_name, name)] = [summarise([r], scenario)[key] for r in runs]
            interval = mean_interval(per_seed[(scenario_name, name)])
            baseline = per_seed.get((scenario_name, "uniform"))
            versus = (
                f"{probability_of_improvement(per_seed[(scenario_name, name)], baseline):.2f}"
                if baseline is not None and name != "uniform"
                else "-"
            )
            values = per_seed[(scenario_name, name)]
            iqm = interquartile_mean(values) if len(values) >= MIN_VALUES_FOR_IQM else float("nan")
            summary[f"{key}_low"], summary[f"{key}_high"], summary[f"{key}_iqm"] = interval.low, interval.high, iqm
            rows.append(
                [
                    scenario_name,
                    name,
                    at,
                    f"{summary['mean_error']:.3f}",
                    f"{summary['distance']:.3f}",
                    f"{summary['inside']:.2f}",
                    f"{summary['spread']:.3f}",
                    f"{summary['particle_distance']:.3f}",
                    recovery,
                    "-" if np.isnan(summary["mastered"]) else f"{summary['mastered']:.2f}",
                    f"{key} {interval}",
                    f"{iqm:.2f}" if not np.isnan(iqm) else "-",
                    versus,
                ]
            )
            print(" | ".join(rows[-1]), flush=True)
    seconds = time.perf_counter() - start
    print()
    print(f"Teacher benchmark, seeds {args.seeds}, {seconds:.0f} s")
    print(machine_line())
    print(command_line())
    for name in args.samplers:
        print(f"  {name}: {SAMPLERS[name][0]}, {SAMPLERS[name][2]} tasks per update")
    headers = ["scenario", "sampler", "window", "|mean - best|", "mean distance", "inside", "spread", "particle dist."]
    headers += ["recovered", "mastered", "95% CI over seeds", "IQM", "P(> uniform)"]
    print_table(headers, rows)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({"seeds": args.seeds, "seconds": seconds, "results": results}, indent=2))
    plot(curves, args.samplers, args.figure)


def diagnose(seeds: list[int]) -> None:
    """Measurements behind docs/curriculum_diagnosis.md, on ``SVPG(6, 2)`` and the 2D bump, 200 updates."""
    scenario = SCENARIOS["bump-2d"]
    grid = np.random.default_rng(0).uniform(size=(400, 2))
    toward = np.sign(scenario.best(0) - grid)

    def measure(make: Callable[[int], SVPG]) -> dict[str, float]:
        out: dict[str, list[float]] = {}
        for seed in seeds:
            svpg = make(seed)
            recorded: list[tuple[np.ndarray, np.ndarray]] = []
            critic_step = svpg._critic_step

            def spy(rewards: np.ndarray, critic_step: Any = critic_step, svpg: SVPG = svpg, recorded: list = recorded) -> Any:
                advantages, losses = critic_step(rewards)
                assert svpg.rollout is not None
                true_change = []
                for index, rollout in enumerate(svpg.rollout):
                    before = scenario.score(rollout["states"].astype(float), 0, np.random.default_rng(0))
                    after = rewards[sum(len(r["dones"]) for r in svpg.rollout[:index]) :][: len(rollout["dones"])]
                    true_change.append(after - before)
                recorded.append((th.cat(advantages).numpy(), np.concatenate(true_change)))
                return advantages, losses

            svpg._critic_step = spy  # type: ignore[method-assign]
            rng = np.random.default_rng(seed)
            ratios, repulsion_wins, errors = [], [], []
            cosines, mean_norms = [], []
            for update in range(scenario.updates):
                proposals = svpg.propose()
                rollout = svpg.rollout
                assert rollout is not None
                if svpg.action_type == "continuous":
                    for index, particle in enumerate(rollout):
                        with th.no_grad():
                            mean = svpg.actor(index).mean(th.as_tensor(particle["states"])).numpy()  # type: ignore[operator]
                        steps = svpg._step_direction(particle["actions"].astype(float))
                        cos = (mean * steps).sum(-1) / (np.linalg.norm(mean, axis=-1) * np.linalg.norm(steps, axis=-1) + 1e-12)
                        cosines += list(cos)
                        mean_norms += list(np.linalg.norm(mean, axis=-1))
                stats = svpg.update(scenario.score(proposals, update, rng))
                ratios.append(stats["driving_to_repulsion"])
                errors.append(float(np.linalg.norm(proposals.mean(axis=0) - scenario.best(update))))
                if update == scenario.updates - 1:
                    repulsion_wins.append(_repulsion_share(svpg, scenario, update))
            advantages = np.concatenate([a for a, _ in recorded])
            changes = np.concatenate([c for _, c in recorded])
            moved = np.abs(changes) > 1e-6
            with th.no_grad():
                states = th.as_tensor(grid, dtype=th.float32)
                if svpg.action_type == "discrete":
                    direction = np.stack([np.sign(a.logits(states).numpy()) for a in svpg.actors])  # type: ignore[operator]
                else:
                    direction = np.stack([np.sign(a.mean(states).numpy()) for a in svpg.actors])  # type: ignore[operator]
            values = {
                "sign agreement": float((np.sign(advantages[moved]) == np.sign(changes[moved])).mean()),
                "advantage-change correlation": float(np.corrcoef(advantages[moved], changes[moved])[0, 1]),
                "driving / repulsion": float(np.median(ratios)),
                "repulsion-dominated coordinates": float(np.mean(repulsion_wins)),
                "policy points toward best": float((direction == toward[None]).mean()),
                "|mean - best| at 200": float(np.mean(errors[-10:])),
            }
            if cosines:
                values["cos(step, policy mean)"] = float(np.mean(cosines[-300:]))
                values["|policy mean| / std"] = float(
                    np.mean(mean_norms[-300:]) / float(np.mean([a.log_std.exp().mean().item() for a in svpg.actors]))  # type: ignore[operator]
                )
            for key, value in values.items():
                out.setdefault(key, []).append(value)
        return {key: float(np.mean(v)) for key, v in out.items()}

    variants: dict[str, Callable[[int], SVPG]] = {
        "ADR defaults": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s),
        "ADR + gamma 0": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s, gamma=0.0),
        "ADR + gamma 0 + lr 1e-2": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s, gamma=0.0, lr=1e-2),
        "ADR + previous-reward baseline": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s, baseline="previous_reward"),
        "ADR + discrete": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s, action_type="discrete"),
        "ADR + temperature 1": lambda s: SVPG.adr_defaults(6, 2, horizon=10**6, seed=s, temperature=1.0),
        "default": lambda s: SVPG(6, 2, horizon=10**6, seed=s),
        "default, critic baseline": lambda s: SVPG(6, 2, horizon=10**6, seed=s, baseline="critic"),
        "default, continuous": lambda s: SVPG(6, 2, horizon=10**6, seed=s, action_type="continuous"),
        "default, gamma 0.99": lambda s: SVPG(6, 2, horizon=10**6, seed=s, gamma=0.99),
        "default, lr 3e-4": lambda s: SVPG(6, 2, horizon=10**6, seed=s, lr=3e-4),
        "default, unnormalised advantages": lambda s: SVPG(6, 2, horizon=10**6, seed=s, normalize_advantage=False),
        "default, temperature 1": lambda s: SVPG(6, 2, horizon=10**6, seed=s, temperature=1.0),
        "default, step 0.05": lambda s: SVPG(6, 2, horizon=10**6, seed=s, max_step_length=0.05),
    }
    rows = []
    keys: list[str] = []
    columns: list[str] = []
    for name, make in variants.items():
        values = measure(make)
        keys = keys or list(values)
        columns = keys + [k for k in ("cos(step, policy mean)", "|policy mean| / std") if k not in keys]
        rows.append([name] + [f"{values.get(k, float('nan')):.3f}" for k in columns])
        print(" | ".join(rows[-1]), flush=True)
    print()
    print(f"Diagnosis on bump-2d: SVPG(6, 2, horizon=10**6), 200 updates, seeds {seeds}")
    print(machine_line())
    print(command_line())
    print_table(["configuration"] + columns, rows)


def _repulsion_share(svpg: SVPG, scenario: Scenario, update: int) -> float:
    """Fraction of parameter coordinates where the Stein repulsion outweighs the driving term, on a fresh rollout."""
    snapshot = (svpg.rng.bit_generator.state, svpg.states.copy(), svpg.episode_steps.copy(), svpg.state_rewards.copy())
    proposals = svpg.propose()
    rewards = scenario.score(proposals, update, np.random.default_rng(0))
    assert svpg.rollout is not None
    advantages = [th.as_tensor(rewards[i * svpg.rollout_length : (i + 1) * svpg.rollout_length]) for i in range(6)]
    advantages = [a - th.cat(advantages).mean() for a in advantages]
    gradients = []
    for index, rollout in enumerate(svpg.rollout):
        actor = svpg.actor(index)
        log_probs = actor.distribution(th.as_tensor(rollout["states"])).log_prob(th.as_tensor(rollout["actions"])).sum(-1)
        grads = th.autograd.grad((log_probs * advantages[index]).sum(), list(actor.parameters()))
        gradients.append(th.nn.utils.parameters_to_vector(grads))
    driving, repulsive = stein_terms(svpg._actor_points(), th.stack(gradients), svpg.temperature)
    svpg.rng.bit_generator.state, svpg.states, svpg.episode_steps, svpg.state_rewards = snapshot
    svpg._rollout = None
    return float((repulsive.abs() > driving.abs()).float().mean())


def main() -> None:
    parser = make_parser(__doc__, threads=1)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--samplers", nargs="+", choices=sorted(SAMPLERS), default=DEFAULT_SAMPLERS)
    parser.add_argument("--diagnose", action="store_true", help="measure why the ADR defaults learn slowly instead")
    parser.add_argument("--output", type=pathlib.Path, default=RESULTS / "teacher.json")
    parser.add_argument("--figure", type=pathlib.Path, default=pathlib.Path("docs/images/teacher.png"))
    args = parse(parser)
    if args.diagnose:
        diagnose(args.seeds)
    else:
        benchmark(args)


if __name__ == "__main__":
    main()
