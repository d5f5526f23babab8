"""Which way of stepping many Ant envs is faster on this machine: worker processes running the task env's own
``env.step`` (what sb3-meta uses), or MuJoCo's threaded ``mujoco.rollout.Rollout(nthread=...)``?

``rollout`` steps the physics only (state in, state out: no observation, reward or termination). Ant's observation
and contact cost need ``cfrc_ext``, which rollout does not return; gymnasium gets it from ``mj_rnePostConstraint``
after ``mj_step``. The ``rollout + cfrc_ext`` rows add the least work that recovers it (per env: load the state,
``mj_forward``, ``mj_rnePostConstraint``), still without observation or reward code, so they are a lower bound on
the cost of a rollout-based Ant. All rates are env steps (``frame_skip`` physics steps) per second over
``--envs`` sub-envs; random actions.

    python benchmarks/rollout_vs_processes.py --envs 800 --steps 30 --repeats 3
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch as th
from bench_utils import command_line, machine_line, make_parser, median_range, parse, print_table
from mujoco import rollout

import sb3_meta
from sb3_meta.envs import SubprocTaskVecEnv

ENV_ID = "sb3_meta/AntVelocity-v0"


def single_env_rate(env: gym.Env, n_steps: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (n_steps, *env.action_space.shape))
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def processes_rate(env: gym.Env, n_envs: int, n_steps: int, workers: int, rng: np.random.Generator) -> float:
    vec_env = SubprocTaskVecEnv(env, horizon=10**6, n_workers=workers)
    try:
        vec_env.reset(np.full((n_envs, 1), 1.0), seed=0)  # starts the workers: not timed
        actions = rng.uniform(-1, 1, (n_steps, n_envs, *env.action_space.shape))
        start = time.perf_counter()
        for action in actions:
            vec_env.step(action)
        return n_steps * n_envs / (time.perf_counter() - start)
    finally:
        vec_env.close()


def rollout_rate(env: gym.Env, n_envs: int, n_steps: int, nthread: int, cfrc_ext: bool, rng: np.random.Generator) -> float:
    unwrapped = env.unwrapped
    model, frame_skip = unwrapped.model, unwrapped.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    env.reset(seed=0)
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, unwrapped.data, state, spec)
    states = np.tile(state, (n_envs, 1))
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    scratch = mujoco.MjData(model)
    controls = rng.uniform(-1, 1, (n_steps, n_envs, 1, model.nu)).repeat(frame_skip, axis=2)
    with rollout.Rollout(nthread=nthread) as runner:
        start = time.perf_counter()
        for control in controls:
            out_state, _ = runner.rollout(model, datas, states, control)
            states = out_state[:, -1]
            if cfrc_ext:
                for row in states:
                    mujoco.mj_setState(model, scratch, row, spec)
                    mujoco.mj_forward(model, scratch)
                    mujoco.mj_rnePostConstraint(model, scratch)
        return n_steps * n_envs / (time.perf_counter() - start)


def main() -> None:
    parser = make_parser(__doc__, threads=None)
    parser.add_argument("--envs", type=int, default=800, help="sub-envs stepped together (MAML's 40 x 20)")
    parser.add_argument("--steps", type=int, default=30, help="vectorised steps per timing")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parse(parser)
    th.set_num_threads(1)
    env = gym.make(ENV_ID)
    rng = np.random.default_rng(0)
    cases = {
        "gymnasium env.step, 1 process": lambda: single_env_rate(env, args.steps * 100, rng),
        f"env.step in {args.workers} worker processes": lambda: processes_rate(env, args.envs, args.steps, args.workers, rng),
        "rollout, physics only, 1 thread": lambda: rollout_rate(env, args.envs, args.steps, 1, False, rng),
        f"rollout, physics only, {args.workers} threads": lambda: rollout_rate(
            env, args.envs, args.steps, args.workers, False, rng
        ),
        f"rollout + cfrc_ext, {args.workers} threads": lambda: rollout_rate(
            env, args.envs, args.steps, args.workers, True, rng
        ),
    }
    load_before = os.getloadavg()[0]
    rates = {name: [case() for _ in range(args.repeats)] for name, case in cases.items()}
    baseline = np.median(rates["gymnasium env.step, 1 process"])
    print(machine_line() + f", mujoco {mujoco.__version__}, sb3-meta {sb3_meta.__version__}")
    print(command_line())
    print(f"{ENV_ID}, {args.envs} sub-envs, load average before {load_before:.2f}, after {os.getloadavg()[0]:.2f}")
    rows = [[name, median_range(r, "{:.0f}"), f"{np.median(r) / baseline:.2f}"] for name, r in rates.items()]
    print_table(["stepping", "env steps/s", "x 1 process"], rows)


if __name__ == "__main__":
    main()
