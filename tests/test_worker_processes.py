"""The worker processes both parallel paths share (sb3_meta.utils.worker_processes): answers in order, each way a
worker can fail turned into its user's error with all workers closed, and no process left after close()."""

from __future__ import annotations

import os
import signal
import time

import pytest

from sb3_meta.utils import worker_processes
from sb3_meta.utils.worker_processes import WorkerFailure, WorkerProcesses, default_start_method
from tests.worker_helpers import add_offset, fail_to_build


class Failed(RuntimeError):
    def __init__(self, failure: WorkerFailure) -> None:
        super().__init__(str(failure))
        self.failure = failure


def _workers(target=add_offset, finish_busy: bool = True) -> WorkerProcesses:
    return WorkerProcesses(
        target, name="test-worker", start_method=default_start_method(), preload=[], error=Failed, finish_busy=finish_busy
    )


@pytest.fixture
def processes():
    workers = _workers()
    yield workers
    workers.close()


def _all_ended(workers) -> bool:
    return all(not worker.process.is_alive() for worker in workers)


def test_answers_come_in_order_and_close_ends_every_worker(processes):
    processes.start(3, (10,))
    started = list(processes.workers)
    assert len(set(processes.pids)) == 3 and os.getpid() not in processes.pids
    for number, worker in enumerate(started):
        processes.send(worker, number)
    assert processes.receive_all(started, timeout=30) == [10, 11, 12]
    os.kill(processes.pids[0], signal.SIGINT)  # a worker ignores Ctrl-C: only the main process reacts to it
    processes.send(started[0], 5)
    assert processes.receive_all(started[:1], timeout=30) == [15]
    processes.close()
    processes.close()
    assert processes.workers == [] and processes.pids == []
    assert _all_ended(started) and [worker.process.exitcode for worker in started] == [0, 0, 0]  # they exited themselves


@pytest.mark.parametrize("how", ["raise", "exit", "kill"])
def test_a_failed_worker_gives_its_users_error_after_all_are_closed(processes, how):
    processes.start(2, (0,))
    started = list(processes.workers)
    processes.send(started[0], 1)
    processes.send(started[1], "exit" if how == "exit" else "raise" if how == "raise" else "sleep")
    if how == "kill":
        os.kill(started[1].process.pid, signal.SIGKILL)
    with pytest.raises(Failed) as error:
        processes.receive_all(started, timeout=30)
    failure = error.value.failure
    assert (failure.index, failure.count, failure.pid, failure.timed_out) == (1, 2, started[1].process.pid, False)
    assert failure.request == ("sleep" if how == "kill" else how)
    if how == "raise":
        assert failure.report.startswith("asked to raise:\nTraceback")
        assert "ValueError: the request was to raise" in failure.report
    else:
        assert failure.report is None
        assert (failure.exitcode, failure.killed_by) == ((3, None) if how == "exit" else (-signal.SIGKILL, "SIGKILL"))
    assert processes.workers == [] and _all_ended(started)


@pytest.mark.parametrize("finish_busy", [True, False])
def test_a_worker_that_does_not_answer_in_time_fails_and_is_ended(monkeypatch, finish_busy):
    monkeypatch.setattr(worker_processes, "_CLOSE_TIMEOUT_S", 1.0)
    processes = _workers(finish_busy=finish_busy)
    processes.start(1, (0,))
    worker = processes.workers[0]
    processes.send(worker, "sleep")
    began = time.monotonic()
    with pytest.raises(Failed) as error:
        processes.receive_all([worker], timeout=0.5)
    assert error.value.failure.timed_out and error.value.failure.report is None
    # past the timeout, close() waited at most its own timeout for the busy worker, or none at all
    assert time.monotonic() - began < 10 and not worker.process.is_alive()
    assert worker.process.exitcode == -signal.SIGTERM


def test_an_error_before_the_first_request_reaches_the_sender():
    processes = _workers(fail_to_build)
    processes.start(1, ())
    worker = processes.workers[0]
    worker.process.join(timeout=30)  # it reported its error and exited: the send finds the pipe closed
    with pytest.raises(Failed) as error:
        processes.send(worker, 1)
        processes.receive_all([worker], timeout=30)
    report = error.value.failure.report
    assert report.startswith("building what it serves:\nTraceback") and "RuntimeError: nothing to build from" in report
    assert processes.workers == []
