"""MuJoCo learning on the MAML paper's protocol (Finn et al. 2017, Sec. 5.3 and Fig. 5): the finished runs of the
``mujoco-standard`` sweep evaluated like the paper's Fig. 5, with its baselines.

For each task family and seed, three policies of the same architecture are adapted with MAML's inner step (the
preset's ``fast_lr``, 20 episodes per step) on the run config's evaluation tasks, on fresh episodes (evaluation
seed ``1000 + seed``, none seen in training), and their average return is measured after 0, 1, 2 and 3 steps:

- ``MAML``: the run's final meta-policy;
- ``pretrained``: the sweep's joint-training run (``n_inner_steps: 0``, one policy trained with the same TRPO step
  on the whole task distribution as a single task, as many updates as MAML's meta-iterations);
- ``random``: a fresh policy with the run's seed (MAML's own initialisation), adapted the same way.

Writes ``fig5.png`` (return against gradient steps, mean and spread over seeds), ``learning_curves.png`` (pre- and
post-adaptation return per meta-iteration), ``table.md`` and ``results.json`` to ``--out``, and prints the table.
Runs not finished yet are listed and left out.

    python benchmarks/mujoco_standard.py --runs runs/mujoco-standard --out benchmarks/results/mujoco-standard
"""

from __future__ import annotations

import csv
import json
import pathlib
import statistics
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from bench_utils import RESULTS, command_line, machine_line, make_parser, parse
from scipy import stats

from sb3_meta import MAML, evaluate_adaptation
from sb3_meta.common.statistics import Interval, difference_interval
from sb3_meta.common.statistics import verdict as interval_verdict
from sb3_meta.experiments.config import RunConfig
from sb3_meta.experiments.sweep import FINISHED_FILE, load_sweep_config

METHODS = ("MAML", "pretrained", "random")
SAMPLER_OF = {"MAML": "maml", "pretrained": "pretrained"}
MAX_STEPS = 3


def returns_after_steps(model: MAML, config: RunConfig, seed: int, n_episodes: int) -> tuple[list[float], dict[str, Any]]:
    """
    :return: the mean return over the evaluation tasks after 0, 1, ..., ``MAX_STEPS`` inner steps, and after one
        step each task's mean and standard deviation over its ``n`` episodes
    """
    assert config.evaluation is not None
    tasks = config.evaluation.task_array(1)
    env = config.make_env()
    out = []
    one_step: dict[str, Any] = {}
    for steps in range(1, MAX_STEPS + 1):
        result = evaluate_adaptation(model, env, tasks, n_episodes=n_episodes, n_steps=steps, seed=seed)
        if steps == 1:
            out.append(float(result.pre_mean.mean()))
            one_step = {"mean": result.post_mean.tolist(), "std": result.post_std.tolist(), "n": n_episodes}
        out.append(float(result.post_mean.mean()))
    env.close()
    return out, one_step


def evaluation_interval(tasks: dict[str, Any], baseline: dict[str, Any], confidence: float = 0.95) -> Interval:
    """
    The difference of two policies' task-averaged returns after one step, with a normal interval from the episodes
    of each task (their means and standard deviations): the evaluation's noise only, for a family with one
    training seed, where the seed-to-seed variation is not measured.

    :param tasks: ``{"mean": [...], "std": [...], "n": episodes}`` per task, of the policy
    :param baseline: likewise, of the baseline, on the same tasks
    """
    squared_errors = []
    for cell in (tasks, baseline):
        std = np.asarray(cell["std"])
        squared_errors.append(float(np.sum(std**2 * cell["n"] / (cell["n"] - 1) / cell["n"])) / len(std) ** 2)
    difference = float(np.mean(tasks["mean"]) - np.mean(baseline["mean"]))
    half = float(stats.norm.ppf(0.5 + confidence / 2)) * float(np.sqrt(sum(squared_errors)))
    return Interval(difference, difference - half, difference + half, confidence)


def learning_curve(run_dir: pathlib.Path) -> dict[str, list[float]]:
    """:return: pre- and post-adaptation return per meta-iteration, from the run's ``progress.csv``"""
    with open(run_dir / "progress.csv") as file:
        rows = list(csv.DictReader(file))
    return {
        phase: [
            float(row[f"rollout/{phase}_adaptation_return"]) for row in rows if row.get(f"rollout/{phase}_adaptation_return")
        ]
        for phase in ("pre", "post")
    }


def evaluate_sweep(config: str, runs: pathlib.Path, n_episodes: int, only: list[str] | None = None) -> dict[str, Any]:
    """:return: per family (those of ``only``, or all): returns after 0-3 steps per method and seed (the finished
    runs), learning curves"""
    sweep = load_sweep_config(config)
    families: dict[str, Any] = {}
    for run in sweep.runs:
        if run.sampler != "maml" or (only is not None and run.distribution not in only):
            continue
        family = families.setdefault(
            run.distribution,
            {
                "env": run.config.env,
                "steps": {m: {} for m in METHODS},
                "one_step_tasks": {m: {} for m in METHODS},
                "curves": {},
                "missing": [],
            },
        )
        dirs = {method: runs / run.distribution / SAMPLER_OF[method] / f"seed{run.seed}" for method in SAMPLER_OF}
        finished = {method: path for method, path in dirs.items() if (path / FINISHED_FILE).exists()}
        family["missing"].extend(str(path.relative_to(runs)) for method, path in dirs.items() if method not in finished)
        if not finished:
            continue
        config = run.config
        models = {
            method: MAML.load(path / "model.zip", env=config.make_env(), device="cpu") for method, path in finished.items()
        }
        models["random"] = config.make_model(device="cpu")  # untrained: MAML's initialisation for this seed
        for method, model in models.items():
            steps, one_step = returns_after_steps(model, config, 1000 + run.seed, n_episodes)
            family["steps"][method][run.seed] = steps
            family["one_step_tasks"][method][run.seed] = one_step
        family["curves"][run.seed] = {method: learning_curve(path) for method, path in finished.items()}
        print(f"{run.distribution} seed {run.seed}: evaluated {', '.join(models)}", flush=True)
    return families


def complete_seeds(family: dict[str, Any]) -> list[int]:
    """:return: the seeds with all three methods evaluated"""
    return sorted(set.intersection(*(set(family["steps"][method]) for method in METHODS)))


def verdict(family: dict[str, Any]) -> str:
    """
    :return: the verdict on the paper's ordering after one step, MAML > pretrained > random: each ">" holds when the
        95% bootstrap interval of the difference of the seed means lies above zero (``statistics.verdict``)
    """
    seeds = complete_seeds(family)
    if not seeds:
        return "not judged yet (no seed with all three methods)"
    one = {method: [family["steps"][method][seed][1] for seed in seeds] for method in METHODS}
    tasks = family.get("one_step_tasks", {})
    single = len(seeds) == 1 and all(seeds[0] in tasks.get(method, {}) for method in METHODS)
    judged = []
    for better, worse in (("MAML", "pretrained"), ("pretrained", "random")):
        if single:
            difference = evaluation_interval(tasks[better][seeds[0]], tasks[worse][seeds[0]])
        else:
            difference = difference_interval(one[better], one[worse])
        judged.append((f"{better} - {worse} {difference}", interval_verdict(difference) == "better"))
    holds = [flag for _, flag in judged]
    word = "reproduced" if all(holds) else ("partly reproduced" if any(holds) else "not reproduced")
    parts = "; ".join(f"{text}: {'better' if flag else 'not significant'}" for text, flag in judged)
    if single:
        return (
            f"{word} on 1 seed (95% intervals over the evaluation episodes: the seed-to-seed variation is not "
            f"measured): {parts}"
        )
    return f"{word} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''}, 95% intervals): {parts}"


def _cell(values: list[float]) -> str:
    digits = 2 if max(abs(v) for v in values) < 10 else 1
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{statistics.mean(values):.{digits}f} +- {statistics.stdev(values):.{digits}f}"


def table(families: dict[str, Any]) -> list[str]:
    """:return: the Markdown table: per family and method, mean +- std over its seeds after 0, 1 and 3 steps"""
    lines = [
        "| task | method | seeds | 0 steps | 1 step | 3 steps | ordering after 1 step (MAML > pretrained > random) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, family in families.items():
        for index, method in enumerate(METHODS):
            steps = list(family["steps"][method].values())
            cells = [_cell([s[k] for s in steps]) if steps else "-" for k in (0, 1, 3)]
            last = verdict(family) if index == 0 else ""
            lines.append(f"| {name if index == 0 else ''} | {method} | {len(steps)} | {' | '.join(cells)} | {last} |")
    return lines


def plot(families: dict[str, Any], out: pathlib.Path) -> None:
    shown = {name: f for name, f in families.items() if f["steps"]["MAML"]}
    if not shown:
        return
    fig, axes = plt.subplots(1, len(shown), figsize=(4.5 * len(shown), 3.6), layout="constrained", squeeze=False)
    for ax, (name, family) in zip(axes[0], shown.items()):
        for method in METHODS:
            if not family["steps"][method]:
                continue
            values = np.array(list(family["steps"][method].values()))
            mean = values.mean(axis=0)
            spread = values.std(axis=0, ddof=1) if len(values) > 1 else np.zeros_like(mean)  # as the table
            ax.errorbar(range(MAX_STEPS + 1), mean, yerr=spread, marker="o", capsize=3, label=f"{method} ({len(values)})")
        ax.set_title(name)
        ax.set_xlabel("number of gradient steps")
        ax.set_xticks(range(MAX_STEPS + 1))
        ax.set_ylabel("average return (horizon 100)")
        ax.legend(title="method (seeds)")
    fig.savefig(out / "fig5.png", dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(shown), figsize=(4.5 * len(shown), 3.6), layout="constrained", squeeze=False)
    for ax, (name, family) in zip(axes[0], shown.items()):
        for method, phase, colour, style in (
            ("MAML", "pre", "tab:blue", "-"),
            ("MAML", "post", "tab:orange", "-"),
            ("pretrained", "pre", "tab:green", "--"),
        ):
            curves = [c[method][phase] for c in family["curves"].values() if method in c]
            if not curves:
                continue
            length = min(len(c) for c in curves)
            values = np.array([c[:length] for c in curves])
            x = np.arange(1, length + 1)
            label = f"{method} {phase}-adaptation" if method == "MAML" else "pretrained (one phase)"
            ax.plot(x, values.mean(axis=0), style, color=colour, label=f"{label} ({len(curves)})")
            if len(values) > 1:
                ax.fill_between(x, values.min(axis=0), values.max(axis=0), color=colour, alpha=0.2)
        ax.set_title(name)
        ax.set_xlabel("meta-iteration")
        ax.set_ylabel("average return (horizon 100)")
        ax.legend(title="curve (seeds; min-max shaded)", fontsize=8)
    fig.savefig(out / "learning_curves.png", dpi=120)
    plt.close(fig)


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--config", default="mujoco-standard", help="the sweep config (with samplers maml, pretrained)")
    parser.add_argument("--runs", type=pathlib.Path, default=pathlib.Path("runs/mujoco-standard"))
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "mujoco-standard")
    parser.add_argument("--n-episodes", type=int, default=20, help="episodes per task and inner step, and after")
    parser.add_argument(
        "--from-results",
        action="store_true",
        help="redraw the table and figures from --out's results.json, evaluating nothing",
    )
    parser.add_argument(
        "--families",
        nargs="+",
        default=None,
        help="evaluate only these families (sweep distribution labels); the others are kept from --out's results.json",
    )
    args = parse(parser)
    saved = load_results(args.out) if args.from_results or args.families else {}
    if args.from_results:
        families = saved
    else:
        evaluated = evaluate_sweep(args.config, args.runs, args.n_episodes, args.families)
        for family in evaluated.values():
            family["evaluated_by"] = command_line().removeprefix("command: ")
        families = {**saved, **evaluated}
    args.out.mkdir(parents=True, exist_ok=True)
    plot(families, args.out)
    lines = table(families)
    missing = [path for family in families.values() for path in family["missing"]]
    commands = sorted({family["evaluated_by"] for family in families.values()})
    header = [machine_line(), *(f"evaluated by: {command}" for command in commands), command_line(), ""]
    footer = ["", f"not finished (left out): {', '.join(missing) if missing else 'none'}"]
    (args.out / "table.md").write_text("\n".join([*header, *lines, *footer]) + "\n")
    if not args.from_results:
        (args.out / "results.json").write_text(json.dumps({"families": families}, indent=1))
    print("\n".join([*header, *lines, *footer]))


def load_results(out: pathlib.Path) -> dict[str, Any]:
    """:return: the families of ``out/results.json``, seeds as ints (JSON keys are strings), each with the command
    that evaluated it"""
    saved = json.loads((out / "results.json").read_text())
    families = {}
    for name, family in saved["families"].items():
        by_seed = {
            key: {m: {int(k): v for k, v in per.items()} for m, per in family.get(key, {}).items()}
            for key in ("steps", "one_step_tasks")
        }
        families[name] = {
            **family,
            **by_seed,
            "evaluated_by": family.get("evaluated_by", saved.get("command", "?").removeprefix("command: ")),
        }
    return families


if __name__ == "__main__":
    main()
