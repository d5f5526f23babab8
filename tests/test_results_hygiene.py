"""``benchmarks/results/`` holds results only: no models, checkpoints, locks or temporary files, no absolute path of
the machine that wrote them, and little enough to commit (a sweep's running state belongs in
``benchmarks/in-progress/``; ``.gitignore`` keeps the rest out)."""

import pathlib
import re

import pytest

RESULTS = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "results"
#: the folder's largest size, in bytes of its files' contents (``du`` adds the filesystem's blocks on top)
MAX_BYTES = 15 * 2**20
TEXT_SUFFIXES = {".json", ".csv", ".md", ".txt", ".yaml", ".yml"}
#: an absolute path of the machine: the prefix starts a path, so that ``runs/tmp/x`` or ``../work/x`` do not count
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|tmp|root|home)/")

pytestmark = pytest.mark.skipif(not RESULTS.is_dir(), reason="no benchmarks/results in this checkout")


def files() -> list[pathlib.Path]:
    return sorted(path for path in RESULTS.rglob("*") if path.is_file())


def relative(paths: list[pathlib.Path]) -> list[str]:
    return [str(path.relative_to(RESULTS)) for path in paths]


def is_temporary(path: pathlib.Path) -> bool:
    """:return: whether ``path`` is a lock, a temporary file (``write_text_atomic``'s ``.<name>.<pid>.tmp<suffix>``
    included) or inside a sweep's per-process ``.sweep/`` folder"""
    name = path.name
    return name.endswith((".lock", ".tmp")) or ".tmp." in name or ".sweep" in path.relative_to(RESULTS).parts


def test_no_models_or_checkpoints():
    models = [path for path in files() if path.suffix == ".zip"]
    checkpoints = [path for path in RESULTS.rglob("checkpoints") if path.is_dir()]
    assert not relative(models + checkpoints)


def test_no_locks_or_temporary_files():
    assert not relative([path for path in files() if is_temporary(path)])


def test_text_files_name_no_absolute_path_of_the_machine():
    offenders = [
        f"{path.relative_to(RESULTS)}:{number}: {line.strip()[:120]}"
        for path in files()
        if path.suffix in TEXT_SUFFIXES
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1)
        if MACHINE_PATH.search(line)
    ]
    assert not offenders


def test_folder_is_small_enough_to_commit():
    sizes = {path: path.stat().st_size for path in files()}
    total = sum(sizes.values())
    largest = sorted(sizes, key=sizes.get, reverse=True)[:10]
    assert total <= MAX_BYTES, (
        f"benchmarks/results holds {total / 2**20:.1f} MB (at most {MAX_BYTES / 2**20:.0f} MB); the largest files: "
        + ", ".join(f"{path.relative_to(RESULTS)} ({sizes[path] / 2**20:.1f} MB)" for path in largest)
    )
