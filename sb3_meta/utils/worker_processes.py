"""Worker processes that answer requests sent over a pipe, and the robust ways to start, wait for and end them.

The main process holds a :class:`WorkerProcesses`: it starts the workers from one target, sends each pickled
requests, reads their answers with a deadline and turns a worker's traceback or death into an error of its user's
own kind (built from a :class:`WorkerFailure`), after closing all the workers. A worker wraps its life in a
:class:`WorkerEnd`, which reads the requests, sends the answers and reports an exception's traceback.

Messages are pickled with :mod:`pickle`, not multiprocessing's own pickler, which would move torch tensors to shared
memory instead of copying them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import signal
import time
import traceback
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from types import TracebackType
from typing import Any, NoReturn

# How often a waiting main process re-checks that its workers are alive (a dead worker's sentinel usually wakes it at
# once; this bounds the delay when it does not).
_POLL_S = 0.5
# How long close() lets the workers finish and exit before terminating them.
_CLOSE_TIMEOUT_S = 5.0
# How long close() waits for more of a busy worker's answer before it counts the answer as complete.
_DRAIN_QUIET_S = 0.05
# The request that tells a worker to exit.
_CLOSE = None

#: the end of the message of a worker that exited without an answer: where its traceback went, and the usual cause
EXIT_HINT = (
    "its traceback, if any, is on stderr. A script that starts workers must guard its top level with "
    '`if __name__ == "__main__":` (workers import the main module).'
)


def default_start_method() -> str:
    """:return: ``"forkserver"`` where this platform has it, else ``"spawn"`` (``"fork"`` is unsafe once torch has
    started its threads)"""
    return "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


class WorkerEnd:
    """
    A worker's end of its pipe, and the frame of the worker's whole life: ``with WorkerEnd(conn) as requests:``.

    Inside the block SIGINT is ignored: Ctrl-C reaches the terminal's whole process group, and only the main process
    should react (by closing its workers). Iterating yields the main process's requests until it asks the worker to
    exit; :meth:`answer` sends the answer to one. An exception leaving the block is sent to the main process as its
    traceback, after :attr:`doing` where that is set; a main process that is gone or closed the pipe ends the worker
    quietly, as there is no one to report to. The pipe is closed when the block ends.

    :param conn: the worker's end of the pipe :class:`WorkerProcesses` made
    """

    def __init__(self, conn: Connection) -> None:
        self._conn = conn
        #: what the worker is doing, put before the traceback of an error it reports (``None``: the traceback alone)
        self.doing: str | None = None

    def __enter__(self) -> WorkerEnd:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return self

    def __iter__(self) -> Iterator[Any]:
        while (request := pickle.loads(self._conn.recv_bytes())) is not _CLOSE:
            yield request

    def answer(self, payload: Any) -> None:
        """Send ``payload`` as the answer to the last request."""
        self._conn.send_bytes(pickle.dumps(("ok", payload)))

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> bool:
        try:
            if isinstance(error, Exception) and not isinstance(error, (EOFError, BrokenPipeError, ConnectionResetError)):
                report = "".join(traceback.format_exception(kind, error, trace))
                if self.doing is not None:
                    report = f"{self.doing}:\n{report}"
                try:
                    self._conn.send_bytes(pickle.dumps(("error", report)))
                except OSError:
                    pass
        finally:
            self._conn.close()
        return isinstance(error, Exception)  # SystemExit and the like still end the worker as they would


@dataclass(eq=False)
class Worker:
    """One worker process and the main process's end of its pipe."""

    process: BaseProcess
    conn: Connection
    #: a request was sent and its answer not read yet
    busy: bool = False
    #: the last request sent, for the error should the worker fail to answer it
    request: Any = None


@dataclass(frozen=True)
class WorkerFailure:
    """What went wrong with a worker, for its user to word the error."""

    #: the worker's place among the workers started, from 0
    index: int
    #: how many workers were started
    count: int
    pid: int | None
    #: the request the worker was answering
    request: Any
    #: the traceback the worker sent (``None``: it sent none)
    report: str | None
    #: whether it failed by not answering within the time allowed (it may still run)
    timed_out: bool
    #: its exit code if it has exited (negative: minus the signal that ended it)
    exitcode: int | None

    @property
    def killed_by(self) -> str | None:
        """:return: the name of the signal that ended the worker (``"SIGKILL"``...), ``None`` if none did"""
        return signal.Signals(-self.exitcode).name if self.exitcode is not None and self.exitcode < 0 else None


def _drain(conn: Connection, deadline: float) -> None:
    """
    Read and drop what a worker sends until it has been quiet for ``_DRAIN_QUIET_S`` (or ``deadline`` passes).

    Raw reads, not ``recv_bytes()``: after Ctrl-C interrupted a read halfway, the pipe holds the rest of a message and
    ``recv_bytes()`` would read it as a length header and wait forever for bytes that never come.
    """
    while conn.poll(min(_DRAIN_QUIET_S, max(0.0, deadline - time.monotonic()))):
        if not os.read(conn.fileno(), 1 << 16):
            return  # the worker closed its end


class WorkerProcesses:
    """
    Worker processes started from one target, each with a pipe to this process; the main process's side of them.

    A worker that raised or died, or did not answer in time, makes the call that was waiting for it close all the
    workers and raise the error that ``error`` builds from a :class:`WorkerFailure`; no call waits for a dead worker.
    Workers are daemons, which multiprocessing ends when the main process exits should :meth:`close` never run.

    :param target: what each worker runs, as ``target(conn, *args)`` with ``conn`` for a :class:`WorkerEnd`; a
        module-level function, which the forkserver and spawn start methods find by name
    :param name: the processes' name, before the worker's index
    :param start_method: the multiprocessing start method
    :param preload: with ``"forkserver"``, the modules the workers need besides the target's and ``__main__``
    :param error: builds the error a failed worker raises (the workers are still as they were when it is called)
    :param finish_busy: whether :meth:`close` lets a worker that is answering a request finish and exit on its own
        (the answer is dropped), rather than terminating it at once
    """

    def __init__(
        self,
        target: Callable[..., None],
        name: str,
        start_method: str,
        preload: Sequence[str],
        error: Callable[[WorkerFailure], Exception],
        finish_busy: bool,
    ) -> None:
        self._target = target
        self._name = name
        self._error = error
        self._finish_busy = finish_busy
        self._context = mp.get_context(start_method)
        if start_method == "forkserver":
            # Imported once in the fork server, not once per worker: torch, SB3 and the envs take seconds to import,
            # and Python <= 3.12 never preloads "__main__" by itself. The list only counts when this process starts
            # its fork server, i.e. on first use.
            self._context.set_forkserver_preload(["__main__", target.__module__, *preload])  # type: ignore[attr-defined]
        #: the running workers, in the order they started
        self.workers: list[Worker] = []

    @property
    def pids(self) -> list[int]:
        """Process ids of the running workers."""
        return [worker.process.pid for worker in self.workers if worker.process.pid is not None]

    def start(self, count: int, args: tuple[Any, ...]) -> None:
        """Start workers, each running ``target(conn, *args)``, until ``count`` run."""
        while len(self.workers) < count:
            conn, child_conn = self._context.Pipe()
            process = self._context.Process(  # type: ignore[attr-defined]
                target=self._target, args=(child_conn, *args), daemon=True, name=f"{self._name}-{len(self.workers)}"
            )
            process.start()
            # Only the worker holds its end, so that it reads end-of-file once the main process is gone.
            child_conn.close()
            self.workers.append(Worker(process, conn))

    def send(self, worker: Worker, request: Any) -> None:
        """Send ``request`` to ``worker``; raises the user's error if it has died."""
        worker.busy = True  # before sending: a send cut short by Ctrl-C also leaves bytes to drain in close()
        worker.request = request
        try:
            worker.conn.send_bytes(pickle.dumps(request))
        except OSError:
            # A worker that could not build what it serves sent its error and exited: report that, if it is there.
            status, payload = self._read(worker)
            self._fail(worker, payload if status == "error" else None)

    def ready(self, workers: Collection[Worker]) -> list[Worker]:
        """:return: those of ``workers`` (each sent a request) that have answered or died, in their order; waits until
        one has, or ``_POLL_S`` seconds at most"""
        ready = set(wait([*(worker.conn for worker in workers), *(worker.process.sentinel for worker in workers)], _POLL_S))
        # A worker that died has a ready sentinel; its pipe may still hold what it sent before.
        return [
            worker
            for worker in workers
            if worker.conn in ready or worker.process.sentinel in ready or not worker.process.is_alive()
        ]

    def receive(self, worker: Worker) -> Any:
        """:return: the answer of a :meth:`ready` worker; raises the user's error if it sent an error or died"""
        status, payload = self._read(worker)
        worker.busy = False
        if status != "ok":
            self._fail(worker, payload)
        return payload

    def receive_all(self, workers: Sequence[Worker], timeout: float | None) -> list[Any]:
        """:return: the answers of ``workers`` (each sent a request), in their order; raises the user's error if one
        fails or they have not all answered ``timeout`` seconds after the call (``None``: no limit)"""
        pending = list(workers)
        answers: dict[int, Any] = {}
        started = time.monotonic()
        while pending:
            for worker in self.ready(pending):
                answers[id(worker)] = self.receive(worker)
                pending.remove(worker)
            if pending and timeout is not None and time.monotonic() - started > timeout:
                self._fail(pending[0], timed_out=True)
        return [answers[id(worker)] for worker in workers]

    def _read(self, worker: Worker) -> tuple[str, Any]:
        """:return: the worker's message, ``("died", None)`` if its pipe holds none and is closed"""
        try:
            if worker.conn.poll():
                return pickle.loads(worker.conn.recv_bytes())
        except (EOFError, OSError):
            pass
        return "died", None

    def _fail(self, worker: Worker, report: str | None = None, timed_out: bool = False) -> NoReturn:
        """
        Close all the workers and raise the user's error for ``worker``.

        :param report: the traceback the worker sent (``None``: it died without one, or timed out)
        :param timed_out: whether it did not answer in time
        """
        if report is None and not timed_out:
            worker.process.join(timeout=1.0)  # its exit code tells how it died
        error = self._error(
            WorkerFailure(
                index=self.workers.index(worker),
                count=len(self.workers),
                pid=worker.process.pid,
                request=worker.request,
                report=report,
                timed_out=timed_out,
                exitcode=worker.process.exitcode,
            )
        )
        self.close()
        raise error

    def close(self) -> None:
        """End the workers: each when it reads the request to exit (a busy one after it has finished its request, its
        answer dropped, with ``finish_busy``; at once by SIGTERM without), those still running ``_CLOSE_TIMEOUT_S``
        seconds later by SIGTERM, then SIGKILL. Safe to call twice."""
        workers, self.workers = self.workers, []
        deadline = time.monotonic() + _CLOSE_TIMEOUT_S
        for worker in workers:
            if worker.busy and not self._finish_busy:
                worker.process.terminate()
                continue
            try:
                # An unread answer can block the worker in its send; drop it so the worker can read the request to exit.
                if worker.busy and worker.process.is_alive():
                    _drain(worker.conn, deadline)
                worker.conn.send_bytes(pickle.dumps(_CLOSE))
            except (EOFError, OSError):
                pass
        for worker in workers:
            worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(timeout=1.0)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
