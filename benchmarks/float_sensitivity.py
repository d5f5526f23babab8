"""How much float32 rounding alone moves MAML-TRPO's parameters: the same seeded Navigation2D training twice, the
second with the curvature products summed over blocks of another size (the same sums in another order), and the
relative difference of the parameters after each meta-iteration (1 torch thread, so that nothing else differs).

    python benchmarks/float_sensitivity.py --iterations 5 --block-sizes 256 512

Two versions of the code compare the same way: each saves its parameters (``--save``, run once with each checkout
first on ``PYTHONPATH``), then ``--compare`` prints the differences:

    PYTHONPATH=<checkout A> python benchmarks/float_sensitivity.py --save a.pt
    PYTHONPATH=<checkout B> python benchmarks/float_sensitivity.py --save b.pt
    python benchmarks/float_sensitivity.py --compare a.pt b.pt
"""

from __future__ import annotations

import pathlib

import torch as th
from bench_utils import command_line, make_parser, navigation_maml, parse

import sb3_meta
import sb3_meta.maml.mlp_curvature as mlp_curvature
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations


def train(block_size: int, iterations: int, seed: int) -> list[th.Tensor]:
    """:return: the flat parameters after each of ``iterations`` meta-iterations"""
    mlp_curvature.BLOCK_SIZE = block_size
    model = navigation_maml(seed)
    history = []
    for _ in range(iterations):
        model.learn(10**9, callback=StopTrainingOnMaxIterations(1), reset_num_timesteps=False)
        history.append(th.cat([p.detach().flatten().clone() for p in model.policy.parameters()]))
    return history


def main() -> None:
    parser = make_parser(__doc__, threads=None, seed=0)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--block-sizes", type=int, nargs=2, default=[256, 512])
    parser.add_argument("--save", type=pathlib.Path, help="train once (default block size) and save the parameters")
    parser.add_argument("--compare", type=pathlib.Path, nargs=2, help="two files written by --save")
    args = parse(parser)
    th.set_num_threads(1)
    if args.save is not None:
        th.save(train(mlp_curvature.BLOCK_SIZE, args.iterations, args.seed), args.save)
        print(f"saved the parameters after each of {args.iterations} iterations ({sb3_meta.__file__}) to {args.save}")
        return
    if args.compare is not None:
        first, second = (th.load(path) for path in args.compare)
        title = f"parameters of {args.compare[0]} vs {args.compare[1]}"
    else:
        default = mlp_curvature.BLOCK_SIZE
        first, second = (train(size, args.iterations, args.seed) for size in args.block_sizes)
        mlp_curvature.BLOCK_SIZE = default
        sizes = " vs ".join(str(size) for size in args.block_sizes)
        title = f"Navigation2D, seed {args.seed}, 1 torch thread: parameters with block sizes {sizes}"
    print(title)
    print(command_line())
    for iteration, (a, b) in enumerate(zip(first, second), start=1):
        print(f"after iteration {iteration}: relative difference {float((a - b).norm() / a.norm()):.2e}")


if __name__ == "__main__":
    main()
