"""Where one outer-step phase spends its time, operator by operator: every aten call of the phase timed alone
(a ``TorchDispatchMode`` around each call), summed by operator and input shapes, as a table of the largest. It
shows what the matrix products take and what the element-wise passes, the tangents' set-up and the activations
take beside them (the phase table of ``outer_step_flops.py`` gives only the totals).

    python benchmarks/outer_step_ops.py --threads 2 --phase "CG: whole H v (J v, F u, J^T w)"

With ``--replay`` it measures instead what the phase's matrix products take without anything around them: it
records the phase's matrix-product calls with their operands, then times, alternating, the whole phase, all its
matrix products replayed back to back, and only the hidden-layer ones (every operand dimension at least
``--wide``): the least time that code fusing everything else into them could take, with MKL's kernels.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable

import torch as th
from bench_utils import command_line, machine_line, make_parser, median_range, navigation_maml, parse, print_table
from outer_step_flops import outer_step_phases
from torch.utils._python_dispatch import TorchDispatchMode

#: the aten operators that are matrix products
MATRIX_PRODUCTS = {"bmm", "baddbmm", "baddbmm_", "mm", "addmm", "addmm_", "matmul"}


class OperatorTimer(TorchDispatchMode):
    """Times each aten call (the call alone, not the mode's own bookkeeping), keyed by operator and input shapes."""

    def __init__(self) -> None:
        super().__init__()
        self.seconds: collections.Counter[tuple[str, str]] = collections.Counter()
        self.calls: collections.Counter[tuple[str, str]] = collections.Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        start = time.perf_counter()
        out = func(*args, **(kwargs or {}))
        elapsed = time.perf_counter() - start
        shapes = " ".join(str(list(a.shape)) for a in args if isinstance(a, th.Tensor))
        key = (str(func.overloadpacket.__name__), shapes)
        self.seconds[key] += elapsed
        self.calls[key] += 1
        return out


class MatrixProductRecorder(TorchDispatchMode):
    """Records each matrix-product call with its operands (references: the phase's own tensors)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[object, tuple, dict]] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func.overloadpacket.__name__ in MATRIX_PRODUCTS:
            self.calls.append((func, args, kwargs or {}))
        return func(*args, **(kwargs or {}))


def is_wide(args: tuple, wide: int) -> bool:
    """:return: whether every matrix dimension of the call's tensor operands is at least ``wide``"""
    return all(min(a.shape[-2:]) >= wide for a in args if isinstance(a, th.Tensor) and a.dim() >= 2)


@th.no_grad()
def replay(calls: list[tuple[object, tuple, dict]]) -> float:
    """:return: seconds to run ``calls`` back to back (no autograd: their results are not used)"""
    start = time.perf_counter()
    for func, args, kwargs in calls:
        func(*args, **kwargs)
    return time.perf_counter() - start


def replay_rows(run: Callable[[], object], label: str, repeats: int, wide: int, scale: float, fmt: str) -> list[list[str]]:
    """
    Record the matrix-product calls of one ``run()``, then alternate ``run()`` with those calls replayed, all of
    them and the wide ones alone.

    :param label: the table's name for ``run``
    :param scale: unit of the times (``1e3``: milliseconds), printed with ``fmt``
    :return: the rows ``[what runs, calls, median (min-max)]``
    """
    recorder = MatrixProductRecorder()
    with recorder:
        run()
    everything = recorder.calls
    hidden = [call for call in everything if is_wide(call[1], wide)]
    times: dict[str, list[float]] = {label: [], "all matrix products": [], "hidden-layer products": []}
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times[label].append(time.perf_counter() - start)
        times["all matrix products"].append(replay(everything))
        times["hidden-layer products"].append(replay(hidden))
    counts = {label: "-", "all matrix products": str(len(everything)), "hidden-layer products": str(len(hidden))}
    return [[name, counts[name], median_range([scale * t for t in values], fmt)] for name, values in times.items()]


def main() -> None:
    parser = make_parser(__doc__, seed=0)
    parser.add_argument("--phase", default="CG: whole H v (J v, F u, J^T w)", help="a phase of outer_step_flops.py")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--replay", action="store_true", help="time the phase's matrix products alone (see above)")
    parser.add_argument("--wide", type=int, default=32, help="with --replay: the hidden-layer products' least width")
    args = parse(parser)
    model = navigation_maml(args.seed)
    phases = outer_step_phases(model)
    if args.phase not in phases:
        parser.error(f"--phase must be one of {sorted(phases)}, not {args.phase!r}")
    function = phases[args.phase][0]
    function()  # warm-up
    if args.replay:
        rows = replay_rows(function, "phase", args.repeats, args.wide, 1e3, "{:.1f}")
        print(f"The outer-step phase {args.phase!r} on sb3_meta/Navigation2D-v0 against its matrix products alone,")
        print(f"replayed back to back on the phase's own operands; median (min-max) of {args.repeats}, alternating")
        print(machine_line())
        print(command_line())
        print_table(["what runs", "calls", "ms"], rows)
        return
    untimed = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        function()
        untimed.append(time.perf_counter() - start)
    timer = OperatorTimer()
    with timer:
        for _ in range(args.repeats):
            function()
    phase_ms = 1e3 * sorted(untimed)[len(untimed) // 2]
    total_ms = 1e3 * sum(timer.seconds.values()) / args.repeats
    print(f"Operators of the outer-step phase {args.phase!r} on sb3_meta/Navigation2D-v0, {args.repeats} runs")
    print(machine_line())
    print(command_line())
    print(f"phase alone: {phase_ms:.1f} ms (median); its aten calls, each timed alone: {total_ms:.1f} ms per run")
    rows = []
    for key, seconds in timer.seconds.most_common(args.top):
        per_run = 1e3 * seconds / args.repeats
        calls = timer.calls[key] // args.repeats
        rows.append(
            [
                key[0],
                key[1],
                str(calls),
                f"{1e6 * seconds / timer.calls[key]:.1f}",
                f"{per_run:.2f}",
                f"{100 * per_run / total_ms:.1f}",
            ]
        )
    print_table(["operator", "input shapes", "calls per run", "us per call", "ms per run", "% of the calls' time"], rows)


if __name__ == "__main__":
    main()
