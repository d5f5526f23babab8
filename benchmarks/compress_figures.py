"""Store the figures under ``benchmarks/results/`` as 256-colour PNGs, so that the folder stays small enough to commit.

matplotlib writes full-colour RGBA PNGs; a plot's few colours and antialiased edges fit in a 256-colour palette with
no visible change, at about half the size. A PNG already in palette mode, or one that would not shrink, is left as
it is, so running this again changes nothing. ``publish_sweep.py`` runs it on a published sweep's folder.

    python benchmarks/compress_figures.py [folder ...]   # default: benchmarks/results
"""

from __future__ import annotations

import argparse
import io
import pathlib

from PIL import Image

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def compress_png(path: pathlib.Path) -> int:
    """:return: the bytes saved by rewriting ``path`` with a 256-colour palette (0 where it is left as it is)"""
    data = path.read_bytes()
    image = Image.open(io.BytesIO(data))
    if image.mode not in ("RGB", "RGBA"):
        return 0
    buffer = io.BytesIO()
    image.convert("RGBA").quantize(256, method=Image.Quantize.FASTOCTREE).save(buffer, format="PNG", optimize=True)
    if buffer.tell() >= len(data):
        return 0
    path.write_bytes(buffer.getvalue())
    return len(data) - buffer.tell()


def compress_figures(folder: pathlib.Path) -> int:
    """:return: the bytes saved over every PNG below ``folder``"""
    return sum(compress_png(path) for path in sorted(folder.rglob("*.png")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=pathlib.Path, nargs="*", default=[RESULTS])
    args = parser.parse_args()
    for folder in args.folders:
        print(f"{folder}: {compress_figures(folder) / 2**20:.1f} MB saved")


if __name__ == "__main__":
    main()
