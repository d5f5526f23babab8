"""Train one run into one folder, resumable: started again on its folder, a run continues from its last checkpoint.

Folder layout: ``config.json`` (the resolved config), ``progress.csv`` (logger, one row per meta-iteration),
``checkpoints/`` (exact resume points), ``model.zip``, ``curriculum.csv``/``.png`` (samplers that record proposals;
the figure for 1D and 2D tasks), ``learning_curves.csv`` (when the config has ``learning_curves``),
``evaluation.csv``/``.json`` and a heatmap or curve figure (when the config has an evaluation; the figure for 2D or
1D tasks), and last
``summary.json``: its presence means the run is finished.
"""

from __future__ import annotations

import csv
import json
import pathlib
import time
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, filter_excluded_keys, make_output_format

from sb3_meta.common.callbacks import IterationPrinter, MetaCheckpointCallback, StopTrainingOnMaxIterations, list_checkpoints
from sb3_meta.common.plotting import plot_curriculum, plot_task_curve, plot_task_heatmap, save_curriculum_csv
from sb3_meta.envs.task_space import get_task_env
from sb3_meta.evaluation.adaptation import evaluate_adaptation
from sb3_meta.evaluation.learning_curves import LEARNING_CURVES_FILE, TaskLearningCurves
from sb3_meta.experiments.config import RunConfig, rename_old_keys
from sb3_meta.experiments.run_folder import FINISHED_FILE, is_finished
from sb3_meta.maml.meta_algorithm import MetaAlgorithm
from sb3_meta.utils.files import write_text_atomic

CHECKPOINT_PREFIX = "maml"


class ContinuedCSVOutputFormat(CSVOutputFormat):
    """
    SB3's CSV output that first rewrites the rows of the iterations a resumed run has already done (up to its
    checkpoint), so that ``progress.csv`` always holds one row per completed meta-iteration, none twice.

    :param filename: the CSV file
    :param keep_until_iteration: rows whose ``train/n_updates`` is at most this are kept
    """

    def __init__(self, filename: str | pathlib.Path, keep_until_iteration: int) -> None:
        rows: list[dict[str, str]] = []
        keys: list[str] = []
        path = pathlib.Path(filename)
        if keep_until_iteration > 0 and path.exists():
            with path.open(newline="") as handle:
                reader = csv.DictReader(handle)
                keys = list(reader.fieldnames or [])
                rows = [row for row in reader if float(row.get("train/n_updates") or 0) <= keep_until_iteration]
        super().__init__(str(path))
        if keys:
            self.keys = keys
            writer = csv.DictWriter(self.file, fieldnames=keys, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            self.file.flush()

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        # SB3 appends a row's new keys in set order, so the columns came in another order in every run: append them
        # in a stable order (PROGRESS_COLUMNS first, then by name), rewriting the header as SB3 does.
        key_values = filter_excluded_keys(key_values, key_excluded, "csv")
        extra = sorted(key_values.keys() - set(self.keys), key=_column_order)
        if extra:
            self.file.seek(0)
            lines = self.file.readlines()
            self.file.seek(0)
            self.keys.extend(extra)
            self.file.write(",".join(self.keys) + "\n")
            for line in lines[1:]:
                self.file.write(line[:-1] + self.separator * len(extra) + "\n")
        super().write(key_values, {}, step)


#: the first columns of ``progress.csv``: the meta-iteration (counted over resumes) and the returns
PROGRESS_COLUMNS = ("train/n_updates", "rollout/pre_adaptation_return", "rollout/post_adaptation_return")


def _column_order(key: str) -> tuple[int, str]:
    return (PROGRESS_COLUMNS.index(key), "") if key in PROGRESS_COLUMNS else (len(PROGRESS_COLUMNS), key)


def _check_same_run(run_dir: pathlib.Path, config: RunConfig) -> None:
    saved_path = run_dir / "config.json"
    if saved_path.exists():
        saved = json.loads(saved_path.read_text())
        saved.pop("version", None)
        # A folder written before keys were renamed holds their old names: the same run, resumed without a warning
        # (the package wrote that file, not the user), rewritten with the new names when the run goes on.
        saved = rename_old_keys(saved, str(saved_path), warn=False)
        saved.setdefault("learning_curves", None)  # a folder written before the key existed
        if saved != config.to_dict():
            raise ValueError(
                f"{run_dir} holds another run (its config.json differs from this config); choose another run folder "
                "or delete that one."
            )


def _last_returns(progress_path: pathlib.Path) -> dict[str, float]:
    if not progress_path.exists():
        return {}
    with progress_path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return {}
    last = rows[-1]
    return {f"{phase}_adaptation_return": float(last[f"rollout/{phase}_adaptation_return"]) for phase in ("pre", "post")}


def train_run(
    config: RunConfig,
    run_dir: str | pathlib.Path,
    progress_bar: bool = False,
    verbose: int = 0,
    print_freq: int = 10,
    tensorboard: bool = False,
    device: str = "cpu",
    n_workers: int | None = None,
    adaptive_threads: bool = False,
) -> dict[str, Any]:
    """
    Train the run of ``config`` into ``run_dir``, resuming from the folder's last checkpoint if it has one; seeded
    runs end with the same parameters and evaluation whether or not they were interrupted.

    :param config: the run
    :param run_dir: its folder (created only once the model is built, so a config that cannot run leaves nothing)
    :param progress_bar: show a progress bar
    :param verbose: 0 quiet, 1 the checkpoint a resumed run starts from and one line every ``print_freq``
        iterations, 2 also SB3's logger table
    :param print_freq: iterations between lines at ``verbose=1``
    :param tensorboard: also log to ``run_dir/tensorboard``
    :param device: torch device
    :param n_workers: collection worker processes when the config does not set them (``None``: automatic); seeded
        results are the same for any number, so a sweep sets it to its share of the cores
    :param adaptive_threads: set torch's threads before each meta-iteration to the cores other processes left free
        (:class:`~sb3_meta.common.threads.AdaptiveThreads`; results then are not bitwise reproducible)
    :return: the run summary (also in ``summary.json``): final training returns, evaluation summary, files, times
    """
    run_dir = pathlib.Path(run_dir)
    if is_finished(run_dir):
        _check_same_run(run_dir, config)
        summary: dict[str, Any] = json.loads((run_dir / FINISHED_FILE).read_text())
        return {**summary, "skipped": True}
    _check_same_run(run_dir, config)
    start = time.perf_counter()
    checkpoints = list_checkpoints(run_dir / "checkpoints", CHECKPOINT_PREFIX)
    tensorboard_log = str(run_dir / "tensorboard") if tensorboard else None
    n_workers = config.maml_kwargs.get("n_workers", n_workers)
    if checkpoints:
        model = config.algorithm_class.load(checkpoints[-1], env=config.make_env(), device=device, n_workers=n_workers)
    else:
        model = config.make_model(device=device, tensorboard_log=tensorboard_log, n_workers=n_workers)
    resumed_from = model.n_iterations
    if resumed_from and verbose >= 1:
        print(f"Resumed from the checkpoint of iteration {resumed_from} (of {config.iterations}).", flush=True)
    # The caller has set torch's threads; "auto" lets them follow the free cores from there.
    model.threads = "auto" if adaptive_threads else None
    run_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(run_dir / "config.json", json.dumps(config.to_dict(), indent=2))

    formats: list[KVWriter] = [ContinuedCSVOutputFormat(run_dir / "progress.csv", resumed_from)]
    if verbose >= 2:
        formats.append(make_output_format("stdout", str(run_dir)))
    if tensorboard:
        formats.append(make_output_format("tensorboard", str(run_dir / "tensorboard")))
    model.set_logger(Logger(str(run_dir), formats))  # type: ignore[arg-type]
    remaining = config.iterations - model.n_iterations
    files = ["config.json", "progress.csv", "checkpoints/", *(["tensorboard/"] if tensorboard else [])]
    if remaining > 0:
        callbacks: list[BaseCallback] = [
            StopTrainingOnMaxIterations(remaining),
            MetaCheckpointCallback(config.checkpoint_freq, run_dir / "checkpoints", CHECKPOINT_PREFIX, keep_last=2),
        ]
        if config.learning_curves is not None:
            curves = config.learning_curves
            curve_env = config.make_env()
            callbacks.append(
                TaskLearningCurves(
                    curve_env,
                    curves.task_array(int(get_task_env(curve_env).task_space.shape[0])),
                    run_dir / LEARNING_CURVES_FILE,
                    every=curves.every,
                    n_episodes=curves.n_episodes,
                    n_steps=curves.n_steps,
                    seed=curves.seed,
                    resume_from=resumed_from,
                )
            )
        if verbose == 1:
            callbacks.append(IterationPrinter(print_freq, max_iterations=config.iterations))
        budget = remaining * model.max_timesteps_per_iteration
        model.learn(budget, callback=callbacks, reset_num_timesteps=resumed_from == 0, progress_bar=progress_bar)
    model.logger.close()
    if config.learning_curves is not None:
        files.append(LEARNING_CURVES_FILE)
    model.save(run_dir / "model.zip")
    files.append("model.zip")
    if model.sampler_history:
        save_curriculum_csv(model, run_dir / "curriculum.csv")
        files.append("curriculum.csv")
        # plot_curriculum draws 1D and 2D task spaces (Meta-World's are 3D to 6D: their proposals are in the CSV alone).
        if model.sampler.task_space is not None and model.sampler.task_space.low.size <= 2:
            plot_curriculum(model, path=run_dir / "curriculum.png")
            files.append("curriculum.png")
    summary = {
        "name": config.name or config.env.split("/")[-1],
        "iterations": model.n_iterations,
        "resumed_from_iteration": resumed_from,
        **_last_returns(run_dir / "progress.csv"),
    }
    if config.evaluation is not None:
        summary["evaluation"] = _evaluate(model, config, run_dir)
        figure = summary["evaluation"].pop("figure")
        files += ["evaluation.csv", "evaluation.json", *([figure] if figure else [])]
    summary["files"] = files + [FINISHED_FILE]
    summary["wall_time_s"] = round(time.perf_counter() - start, 2)
    write_text_atomic(run_dir / FINISHED_FILE, json.dumps(summary, indent=2))
    return summary


def _evaluate(model: MetaAlgorithm, config: RunConfig, run_dir: pathlib.Path) -> dict[str, Any]:
    assert config.evaluation is not None
    env = config.make_env()
    protocol = config.evaluation
    tasks = protocol.task_array(int(get_task_env(env).task_space.shape[0]))
    results = evaluate_adaptation(
        model, env, tasks, n_episodes=protocol.n_episodes, n_steps=protocol.n_steps, seed=protocol.seed
    )
    env.close()
    results.save(run_dir / "evaluation.csv")
    results.save(run_dir / "evaluation.json")
    figure: str | None = None
    if tasks.shape[1] == 2:
        figure = "evaluation_heatmap.png"
        plot_task_heatmap(results, titles=[run_dir.name], path=run_dir / figure)
    elif tasks.shape[1] == 1:
        figure = "evaluation_curve.png"
        plot_task_curve(results, path=run_dir / figure)
    # Tasks of more dimensions (Meta-World's) have no figure: the evaluation files hold them.
    return {**results.summary(), "figure": figure}
