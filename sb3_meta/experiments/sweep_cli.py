"""``sb3-meta sweep``: run an experiment's grid of runs (local pool or Ray Tune), resumable, then its report."""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import threading
from typing import Any

from sb3_meta.experiments.costs import cluster_hours, describe_sweeps
from sb3_meta.experiments.report import write_report
from sb3_meta.experiments.run_folder import is_finished
from sb3_meta.experiments.sweep import run_sweep
from sb3_meta.experiments.sweep_config import default_output, load_sweep_config
from sb3_meta.utils.checks import check_count
from sb3_meta.utils.system import available_cores

EPILOG = """examples:
  sb3-meta sweep --list                                  the paper's experiments, with their size
  sb3-meta sweep tiny --output runs/tiny                 run a grid (again: resumes, finished runs skipped)
  sb3-meta sweep navigation-uniform --workers 2
  sb3-meta sweep navigation-uniform --report             only aggregate the finished runs
  sb3-meta sweep my_experiment.yaml --ray auto           each run a Ray Tune trial on the running cluster
"""


def add_sweep_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``sb3-meta`` subcommands; :return: its parser."""
    sweep = subparsers.add_parser(
        "sweep",
        help="run an experiment: a grid of runs (distributions x samplers x seeds), resumable, then its report",
        description="Run every run of an experiment config into OUTPUT/<distribution>/<sampler>/seed<seed>/. Running "
        "the same command again resumes: finished runs are skipped, interrupted ones continue from their checkpoint.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweep.add_argument("config", nargs="?", default=None, help="a package experiment name (see --list) or a YAML/JSON file")
    sweep.add_argument("--list", action="store_true", help="list the package's experiments with their size and exit")
    sweep.add_argument("--machines", type=int, default=None, help="with --list: also the wall time on this many machines")
    sweep.add_argument("--cores", type=int, default=None, help="with --list and --machines: the cores of each machine")
    sweep.add_argument("--output", type=pathlib.Path, default=None, help="sweep folder (default runs/sweeps/<name>)")
    sweep.add_argument(
        "--workers", type=int, default=None, help="runs side by side (default cores / cpus_per_run); threads = cores / workers"
    )
    sweep.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run each run as a Ray Tune trial: 'auto' (the running cluster), an address, or no value (a local Ray)",
    )
    sweep.add_argument("--report", action="store_true", help="only aggregate the finished runs (tables, figures, claims)")
    sweep.add_argument("--no-report", action="store_true", help="do not write the report at the end of the sweep")
    return sweep


def _hours(value: float | None) -> str:
    return "?" if value is None else f"{value:.1f}" if value >= 0.1 else "<0.1"


def _print_list(machines: int | None = None, cores_per_machine: int | None = None) -> None:
    rows = describe_sweeps()
    cores = available_cores()
    cluster = f"{machines}x{cores_per_machine} h" if machines else ""
    print(f"{'experiment':24s} {'runs':>5s} {'iterations':>10s} {'core-h':>8s} {'hours here':>10s} {cluster:>10s}  env")
    bases = []
    for row in rows:
        wall = _hours(cluster_hours(row, machines, cores_per_machine or 1)) if machines else ""
        print(
            f"{row['name']:24s} {row['runs']:5d} {row['iterations']:10d} {_hours(row['core_hours']):>8s} "
            f"{_hours(row['hours']):>10s} {wall:>10s}  {row['env']}"
        )
        if row["basis"] not in bases:
            bases.append(row["basis"])
    print(
        "\ncore-h: iterations x seconds per iteration (one run per core), the CPU cost on any machine; hours here: on "
        f"this machine's {cores} cores, one run per core; "
        + (f"{cluster}: on {machines} machines of {cores_per_machine} cores (Ray), " if machines else "")
        + "never less than the longest run; evaluation not counted. Seconds per iteration:"
    )
    for basis in bases:
        print(f"  {basis}")


class _Terminated(KeyboardInterrupt):
    """SIGTERM (a cluster scheduler, ``kill``): handled as Ctrl-C is, so the runs stop at once and can resume."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise _Terminated


def run_sweep_command(args: argparse.Namespace) -> int:
    """
    Run ``sb3-meta sweep``.

    :return: the exit code: 1 when a run failed or ``--report`` found no finished run, 2 for a bad config or
        arguments, 130 after Ctrl-C, 143 after SIGTERM
    """
    in_main_thread = threading.current_thread() is threading.main_thread()  # where Python allows signal handlers
    previous_handler = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    try:
        if args.list:
            if (args.machines is None) != (args.cores is None):
                raise ValueError("--machines and --cores go together (the cluster's machines and the cores of each)")
            for flag, value in (("--machines", args.machines), ("--cores", args.cores)):
                if value is not None:
                    check_count(flag, value)
            _print_list(args.machines, args.cores)
            return 0
        if args.config is None:
            raise ValueError("name an experiment (sb3-meta sweep --list shows them) or a config file")
        if args.workers is not None:
            check_count("--workers", args.workers)
        sweep = load_sweep_config(args.config)
        if args.report:
            output = args.output or default_output(sweep)
            if not any(is_finished(output / run.relative_dir) for run in sweep.runs):
                print(
                    f"sb3-meta sweep: error: {output} holds no finished run of {sweep.name}, so there is nothing to report; "
                    f"run the sweep first, or give its folder with --output",
                    file=sys.stderr,
                )
                return 1
            write_report(sweep, output)
            return 0
        outcome = run_sweep(sweep, args.output, workers=args.workers, ray_address=args.ray, report=not args.no_report)
    except ValueError as error:
        print(f"sb3-meta sweep: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        print(
            f"sb3-meta sweep: {'terminated' if isinstance(stop, _Terminated) else 'interrupted'}; the running runs were "
            "stopped. Run the same command again to resume them from their checkpoints (finished runs are skipped).",
            file=sys.stderr,
        )
        return 143 if isinstance(stop, _Terminated) else 130
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous_handler)
    if outcome.failed:
        print(f"sb3-meta sweep: {len(outcome.failed)} run(s) failed: {', '.join(outcome.failed)}", file=sys.stderr)
        return 1
    return 0
