"""Ray Tune backend of sweeps (the ``[ray]`` extra): each run is one Tune trial.

Trials train into the same run folders as the local pool and go through the same
:func:`~sb3_meta.experiments.run_execution.execute_run`, so resume and skip behave the same. On a cluster the sweep's output
folder must be on a filesystem every node sees (a shared mount), as the trials write their run folders directly;
Tune's own bookkeeping goes to ``OUTPUT/.ray/``.
"""

from __future__ import annotations

import pathlib
import signal
import threading
from typing import Any

from sb3_meta.experiments.progress import Progress
from sb3_meta.experiments.run_execution import execute_run
from sb3_meta.experiments.sweep_config import SweepConfig, SweepRun
from sb3_meta.utils.system import available_cores

MISSING_RAY = 'Running a sweep with --ray needs Ray Tune: pip install "sb3-meta[ray]"'


def _trial(config: dict[str, Any], payload: list[dict[str, Any]]) -> None:
    """A Tune function trainable: train the run ``config["index"]`` and report how it ended."""
    from ray import tune

    run = payload[config["index"]]
    tune.report(execute_run(run["config"], run["run_dir"], run["threads"]))


def _connect(address: str, num_cpus: int) -> bool:
    """
    Connect to (or start) Ray unless it is already initialised.

    :return: whether this call started the connection (and so must shut it down)
    """
    import ray

    if ray.is_initialized():
        return False
    if address == "local":
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=address, log_to_driver=False)
    return True


def run_with_ray(
    sweep: SweepConfig,
    runs: list[SweepRun],
    output: pathlib.Path,
    address: str,
    progress: Progress,
    workers: int | None = None,
) -> dict[str, dict[str, Any]]:
    """
    Run ``runs`` as Ray Tune trials, each asking for ``cpus_per_run`` CPUs (and ``gpus_per_run`` GPUs).

    :param sweep: the experiment (for its resources)
    :param runs: the runs to do
    :param output: the sweep folder (absolute)
    :param address: ``"local"`` starts Ray on this machine with ``workers * cpus_per_run`` CPUs; ``"auto"`` or an
        address connects to a running cluster. An already initialised Ray (``ray.init`` by the caller) is used as is.
    :param progress: the sweep's progress display, updated as trials start and end
    :param workers: runs side by side on a local Ray (default: all cores)
    :return: per run label, what :func:`execute_run` returned (``"failed"`` for a trial that died)
    """
    try:
        import ray
        from ray import tune
    except ImportError as error:
        raise ValueError(f"{MISSING_RAY} ({error}).") from None

    labels = [run.label for run in runs]
    payload = [
        {"config": run.config.to_dict(), "run_dir": str(output / run.relative_dir), "threads": sweep.cpus_per_run}
        for run in runs
    ]

    class _ProgressCallback(tune.Callback):
        def on_trial_start(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            progress.running.add(labels[trial.config["index"]])
            progress.update()

        def _ended(self, trial: Any, failed: bool) -> None:
            label = labels[trial.config["index"]]
            progress.running.discard(label)
            status = (trial.last_result or {}).get("status")
            if failed or status == "failed":
                progress.failed.append(label)
            else:
                progress.done += 1
            progress.update()

        def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            self._ended(trial, failed=False)

        def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            self._ended(trial, failed=True)

    started = _connect(address, (workers or available_cores()) * sweep.cpus_per_run)
    try:
        resources = {"cpu": sweep.cpus_per_run, "gpu": sweep.gpus_per_run}
        trainable = tune.with_resources(tune.with_parameters(_trial, payload=payload), resources)
        tuner = tune.Tuner(
            trainable,
            param_space={"index": tune.grid_search(list(range(len(runs))))},
            run_config=tune.RunConfig(
                name=sweep.name,
                storage_path=str(output / ".ray"),
                verbose=0,
                callbacks=[_ProgressCallback()],
                failure_config=tune.FailureConfig(max_failures=0),
            ),
        )
        # Tune installs its own SIGINT handler (a flag it polls) and leaves it installed after fit: without this the
        # caller's Ctrl-C would no longer raise KeyboardInterrupt once the sweep has returned.
        sigint_handler = signal.getsignal(signal.SIGINT)
        try:
            grid = tuner.fit()
        finally:
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, sigint_handler)
        results: dict[str, dict[str, Any]] = {}
        for result in (grid[index] for index in range(len(grid))):
            label = labels[(result.config or {})["index"]]
            metrics = result.metrics or {}
            if result.error is not None or "status" not in metrics:
                results[label] = {"status": "failed", "error": f"the Ray trial failed: {result.error}"}
            else:
                results[label] = {key: metrics[key] for key in ("status", "seconds", "error") if key in metrics}
        return results
    finally:
        if started:
            ray.shutdown()
