"""Worker targets for the tests of sb3_meta.utils.worker_processes, in a module the fork server can import by name
(pytest imports the test files under names that are not on its path)."""

from __future__ import annotations

import os
import time
from multiprocessing.connection import Connection

from sb3_meta.utils.worker_processes import WorkerEnd


def add_offset(conn: Connection, offset: int) -> None:
    """Add ``offset`` to each number sent; the requests ``"raise"``, ``"exit"`` and ``"sleep"`` raise, exit (code 3)
    or keep the worker busy for a minute."""
    with WorkerEnd(conn) as requests:
        for request in requests:
            if request == "raise":
                requests.doing = "asked to raise"
                raise ValueError("the request was to raise")
            if request == "exit":
                os._exit(3)
            if request == "sleep":
                time.sleep(60)
            requests.answer(request + offset)


def fail_to_build(conn: Connection) -> None:
    """Fail before reading any request, as a worker that cannot build what it serves."""
    with WorkerEnd(conn) as requests:
        requests.doing = "building what it serves"
        raise RuntimeError("nothing to build from")
