"""The local backend of sweeps: a process pool, one process per run, each pinned to its own cores.

A crashed process fails only its run, and a run process exits when the sweep dies
(:func:`~sb3_meta.experiments.run_execution.execute_run`); Ctrl-C stops the runs at once, to resume from their
checkpoints.
"""

from __future__ import annotations

import json
import multiprocessing
import multiprocessing.forkserver
import multiprocessing.resource_tracker
import os
import pathlib
import shutil
import signal
import threading
import time
import uuid
from typing import Any

from tqdm import tqdm

from sb3_meta.experiments.progress import Progress
from sb3_meta.experiments.run_execution import execute_run
from sb3_meta.experiments.sweep_config import SweepRun
from sb3_meta.utils.files import write_text_atomic
from sb3_meta.utils.system import allowed_cores

#: how long an interrupted sweep lets a run's process end after SIGTERM before killing it
_STOP_TIMEOUT_S = 10.0


def core_slots(cores: list[int], workers: int, threads: int) -> list[list[int]] | None:
    """
    Disjoint sets of ``threads`` cores, one per worker, to pin the sweep's runs to: two runs that share no core
    keep their caches and do not migrate (a few percent faster on the 2-core reference machine). Pinning changes
    no result.

    :param cores: the cores this process may use
    :return: ``None`` when ``workers x threads`` exceeds them (the runs then share all cores, unpinned)
    """
    if workers * threads > len(cores):
        return None
    return [cores[slot * threads : (slot + 1) * threads] for slot in range(workers)]


def _pin_to_cores(cores: list[int] | None) -> None:
    if cores is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cores)


def _pool_worker(
    config: dict[str, Any], run_dir: str, threads: int, result_path: str, parent_alive: Any, cores: list[int] | None
) -> None:
    """The target of a run's process: train the run on ``cores`` and write how it ended to ``result_path``."""
    # Ctrl-C reaches every process of the terminal's group, but the sweep stops its runs itself (SIGTERM): a run's
    # own KeyboardInterrupt traceback would only clutter the sweep's message. Ignored, then unblocked: a fork server's
    # child starts with it blocked (:func:`_start_fork_server`), which the run's own subprocesses should not inherit.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # tqdm's default lock is a multiprocessing semaphore (made by the evaluation's bar even when disabled), which a
    # run stopped by SIGTERM leaves to the resource tracker to warn about; a run shows no bar to share with others.
    tqdm.set_lock(threading.RLock())
    _pin_to_cores(cores)
    result = execute_run(config, run_dir, threads, parent_alive=parent_alive)
    write_text_atomic(result_path, json.dumps(result))


def _start_fork_server() -> None:
    """
    Start the fork server (if not running) with SIGINT blocked, which it keeps through ``exec`` and hands on to the run
    processes it forks: Ctrl-C during its seconds of imports would otherwise print a KeyboardInterrupt traceback
    into the sweep's "interrupted" message. Blocked, not ignored, in this process: a Ctrl-C during the spawn is
    delivered when it ends (as :mod:`multiprocessing.resource_tracker` starts its process).
    """
    # The fork server starts the resource tracker first, which unblocks SIGINT when its own start ends: start it
    # before, so that nothing unblocks SIGINT before the fork server's spawn.
    multiprocessing.resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def run_local(
    runs: list[SweepRun], output: pathlib.Path, workers: int, threads: int, progress: Progress, print_every: float = 30.0
) -> dict[str, dict[str, Any]]:
    """
    Run ``runs`` with at most ``workers`` processes, one per run.

    :param runs: the runs to do
    :param output: the sweep folder
    :param workers: processes side by side
    :param threads: torch threads (and cores, where they fit) of each
    :param progress: the sweep's progress display, updated as runs start and end
    :param print_every: seconds between progress lines when nothing changes
    :return: per run label, what :func:`~sb3_meta.experiments.run_execution.execute_run` returned (``"failed"`` for a
        process that died)
    """
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        # Import the package once in the fork server, not once per run (torch._dynamo: torch's optimisers load
        # it on first use, seconds per process).
        context.set_forkserver_preload(["sb3_meta.experiments.runner", "torch._dynamo"])
        _start_fork_server()
    # Result files of this sweep alone: another sweep on the same folder starts the same runs and must neither
    # delete nor overwrite them.
    results_dir = output / ".sweep" / f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
    results_dir.mkdir(parents=True, exist_ok=True)
    pending = list(runs)
    cores = allowed_cores()
    slots = core_slots(cores, workers, threads) if cores is not None else None
    free_slots = list(range(workers))
    active: dict[str, tuple[Any, pathlib.Path, Any, int]] = {}
    results: dict[str, dict[str, Any]] = {}
    last_print = time.monotonic()
    try:
        while pending or active:
            while pending and len(active) < workers:
                run = pending.pop(0)
                result_path = results_dir / (run.label.replace("/", "__") + ".json")
                result_path.unlink(missing_ok=True)
                parent_alive, alive_writer = context.Pipe(duplex=False)
                slot = free_slots.pop(0)
                process = context.Process(  # type: ignore[attr-defined]
                    target=_pool_worker,
                    args=(
                        run.config.to_dict(),
                        str(output / run.relative_dir),
                        threads,
                        str(result_path),
                        parent_alive,
                        slots[slot] if slots else None,
                    ),
                    name=f"sweep-{run.label}",
                )
                process.start()
                parent_alive.close()
                active[run.label] = (process, result_path, alive_writer, slot)
                progress.running.add(run.label)
                progress.update()
            time.sleep(0.05)
            for label, (process, result_path, alive_writer, slot) in list(active.items()):
                if process.is_alive():
                    continue
                process.join()
                alive_writer.close()
                free_slots.append(slot)
                if result_path.exists():
                    result = json.loads(result_path.read_text())
                else:
                    result = {"status": "failed", "error": f"the run's process died (exit code {process.exitcode})"}
                results[label] = result
                del active[label]
                progress.running.discard(label)
                if result["status"] == "failed":
                    progress.failed.append(label)
                else:
                    progress.done += 1
                progress.update()
            if time.monotonic() - last_print > print_every:
                progress.update(force=True)
                last_print = time.monotonic()
    except BaseException:
        shutil.rmtree(results_dir, ignore_errors=True)
        # Ctrl-C (or an error here): stop the runs now, since multiprocessing would wait for them at exit; each
        # resumes from its last checkpoint when the sweep is started again.
        for process, _, _, _ in active.values():
            process.terminate()
        for process, _, alive_writer, _ in active.values():
            process.join(timeout=_STOP_TIMEOUT_S)
            if process.is_alive():
                process.kill()
                process.join()
            alive_writer.close()
        raise
    shutil.rmtree(results_dir, ignore_errors=True)
    return results
