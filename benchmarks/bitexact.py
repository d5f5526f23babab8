"""Compare the twin runs of ``benchmarks/configs/bitexact-navigation.yaml``: for each seed, every non-timing column
of ``a/.../seedN/progress.csv`` against ``b/.../seedN/progress.csv``, and the final models' parameters.

    sb3-meta sweep benchmarks/configs/bitexact-navigation.yaml --output runs/bitexact --workers 2 --no-report
    python benchmarks/bitexact.py runs/bitexact
"""

from __future__ import annotations

import csv
import pathlib

import torch as th
from bench_utils import make_parser, parse

from sb3_meta import MAML


def rows(path: pathlib.Path) -> list[dict[str, str]]:
    with open(path) as file:
        return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in csv.DictReader(file)]


def main() -> None:
    parser = make_parser(__doc__, threads=None)
    parser.add_argument("runs", type=pathlib.Path)
    args = parse(parser)
    for first in sorted(args.runs.glob("a/*/seed*")):
        second = args.runs / "b" / first.relative_to(args.runs / "a")
        a, b = rows(first / "progress.csv"), rows(second / "progress.csv")
        differing = [index + 1 for index, (x, y) in enumerate(zip(a, b)) if x != y]
        same_model = (first / "model.zip").exists() and (second / "model.zip").exists()
        if same_model:
            pa, pb = (MAML.load(run / "model.zip", device="cpu").policy.state_dict() for run in (first, second))
            same_model = all(th.equal(value, pb[name]) for name, value in pa.items())
        verdict = "identical" if not differing and len(a) == len(b) and same_model else "DIFFER"
        where = f", first differing iteration {differing[0]}" if differing else ""
        print(f"{first.name}: {len(a)} and {len(b)} iterations, {verdict}{where}; final parameters equal: {same_model}")


if __name__ == "__main__":
    main()
