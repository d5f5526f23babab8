"""Speed of torch's ``tanh`` against sb3-meta's ``tanh`` (``2 sigmoid(2 z) - 1``, :mod:`sb3_meta.maml.mlp_curvature`)
and of the value-and-derivatives pass of the curvature caches, on the shapes of a Navigation2D iteration: one
hidden layer of a ``[20 tasks, 256 samples]`` block, and of one sampling step (400 envs). Each row is the median
(min-max) of ``--runs`` timings of ``--calls`` calls, the variants alternating; the largest absolute difference to
``torch.tanh`` is printed too.

    python benchmarks/activation_speed.py --threads 2
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch as th
from bench_utils import command_line, machine_line, make_parser, median_range, parse, print_table

from sb3_meta.maml.mlp_curvature import ACTIVATIONS, tanh


def _torch_tanh_with_derivatives(z: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """The derivatives pass with torch's ``tanh``, as the caches computed it before: ``h``, ``1 - h^2``, ``-2 h d1``."""
    h = th.tanh(z)
    d1 = 1 - h * h
    return h, d1, -2 * h * d1


def _microseconds(function: Callable[[], object], calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        function()
    return 1e6 * (time.perf_counter() - start) / calls


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--calls", type=int, default=200)
    args = parse(parser)
    print(machine_line())
    print(command_line())
    rows = []
    with th.no_grad():
        for label, shape in (("cache block [20, 256, 64]", (20, 256, 64)), ("sampling step [400, 64]", (400, 64))):
            z = th.randn(*shape, generator=th.Generator().manual_seed(0))
            difference = float((tanh(z) - th.tanh(z)).abs().max())
            variants = {
                "torch.tanh": lambda z=z: th.tanh(z),
                "sb3-meta tanh": lambda z=z: tanh(z),
                "torch.tanh + derivatives": lambda z=z: _torch_tanh_with_derivatives(z),
                "sb3-meta + derivatives": lambda z=z: ACTIVATIONS[th.nn.Tanh](z, True),
            }
            times: dict[str, list[float]] = {name: [] for name in variants}
            for function in variants.values():
                function()
            for _ in range(args.runs):
                for name, function in variants.items():
                    times[name].append(_microseconds(function, args.calls))
            for name, values in times.items():
                rows.append([label, name, median_range(values, "{:.1f}"), f"{difference:.1e}"])
    print_table(["shape", "variant", "us per call", "max |tanh - torch.tanh|"], rows)


if __name__ == "__main__":
    main()
