"""Atomic file writes: a reader never sees half a file, and a process killed mid-write leaves the old one."""

from __future__ import annotations

import contextlib
import os
import pathlib
from collections.abc import Iterator


@contextlib.contextmanager
def atomic_path(path: str | pathlib.Path) -> Iterator[pathlib.Path]:
    """
    Give a temporary path beside ``path`` to write to; on success it replaces ``path`` in one rename.

    The temporary name keeps ``path``'s suffix (libraries such as SB3's ``save`` add one when it is missing) and
    holds the process id, so that two processes writing the same file never share a temporary.

    :param path: the file to write
    :return: the temporary path (removed if the write fails)
    """
    target = pathlib.Path(path)
    temporary = target.with_name(f".{target.stem}.{os.getpid()}.tmp{target.suffix}")
    try:
        yield temporary
        os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)


def write_text_atomic(path: str | pathlib.Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as temporary:
        temporary.write_text(text)
