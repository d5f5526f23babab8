"""One run of a sweep, trained in the calling process (a pool worker or a Ray trial) and safe beside other sweeps.

Two sweeps on one folder never train the same run at once (an exclusive lock on the run folder), a run whose
sweep was killed exits instead of training on as an orphan (a pipe from the sweep), and a run's error is written to
its folder instead of taking the sweep down.
"""

from __future__ import annotations

import os
import pathlib
import threading
import time
import traceback
from typing import Any

import torch as th

from sb3_meta.experiments.config import RunConfig
from sb3_meta.experiments.run_folder import ERROR_FILE, is_finished
from sb3_meta.experiments.runner import train_run

#: the status of a run that another sweep on the same folder finished or is training
ELSEWHERE = "elsewhere"


def _exit_with_parent(parent_alive: Any) -> None:
    """
    Exit when the sweep process is gone (killed), so that no orphan run goes on writing into its folder: the sweep
    holds the only write end of ``parent_alive``, so reading it ends when the sweep dies. (Watching the parent pid
    is not enough: a fork server's children have the server as parent, and it lives as long as they do.)
    """
    try:
        parent_alive.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)


class RunHeld(RuntimeError):
    """Another process (another sweep on the same folder) holds the run folder's lock."""


def _lock_run_dir(run_dir: pathlib.Path, timeout: float = 10.0) -> Any:
    """
    Hold an exclusive lock on the run folder for this process's life (released by the OS when it dies), so that
    two sweeps on one folder never train the same run at once. A killed sweep's runs exit within a second
    (:func:`_exit_with_parent`), so a short wait lets a restarted sweep take them over.

    :raises RunHeld: when the lock is still held after ``timeout`` seconds
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        return None
    handle = open(run_dir / ".lock", "w")
    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return handle
        except BlockingIOError:
            if time.monotonic() > deadline:
                handle.close()
                raise RunHeld(f"{run_dir} is being trained by another process (its .lock is held)") from None
            time.sleep(0.2)


def execute_run(
    config: dict[str, Any], run_dir: str, threads: int, parent_alive: Any = None, lock_timeout: float = 10.0
) -> dict[str, Any]:
    """
    Train one run in its folder (resuming or skipping it as ``train_run`` does), in the calling process; every
    error is caught, its traceback written to ``run_dir/error.log``.

    :param config: the run config as a dict (:meth:`RunConfig.to_dict`)
    :param run_dir: the run folder
    :param threads: torch threads of the run
    :param parent_alive: the read end of a pipe whose write end the sweep holds: the process exits when it closes
    :param lock_timeout: seconds to wait for a run folder another process holds
    :return: ``{"status": "finished" | "elsewhere" | "failed", "seconds": ..., "error": ...}``;
        ``"elsewhere"``: another sweep on the same folder finished the run or is training it
    """
    if parent_alive is not None:
        threading.Thread(target=_exit_with_parent, args=(parent_alive,), daemon=True).start()
    th.set_num_threads(threads)
    path = pathlib.Path(run_dir)
    start = time.perf_counter()
    if is_finished(path):  # the sweep starts only unfinished runs: another one finished it since
        return {"status": ELSEWHERE, "seconds": 0.0, "reason": "finished by another process"}
    try:
        path.mkdir(parents=True, exist_ok=True)
        try:
            lock = _lock_run_dir(path, lock_timeout)
        except RunHeld:
            return {"status": ELSEWHERE, "seconds": time.perf_counter() - start, "reason": "being trained by another process"}
        try:
            if is_finished(path):  # finished by another sweep while we waited for the lock
                return {"status": ELSEWHERE, "seconds": 0.0, "reason": "finished by another process"}
            # The run's share of the cores steps its sub-envs too (1: in its own process, no oversubscription).
            train_run(RunConfig.from_dict(config, source=str(path / "config.json")), path, n_workers=threads)
        finally:
            if lock is not None:
                lock.close()
    except BaseException as error:  # a run must never take the sweep down with it
        text = traceback.format_exc()
        (path / ERROR_FILE).write_text(text)
        if isinstance(error, KeyboardInterrupt):
            raise
        return {"status": "failed", "seconds": time.perf_counter() - start, "error": f"{type(error).__name__}: {error}"}
    (path / ERROR_FILE).unlink(missing_ok=True)
    return {"status": "finished", "seconds": time.perf_counter() - start}
