"""Threads that survive a busy machine: the cores other processes leave free decide torch's thread count."""

import csv
import os

import numpy as np
import pytest
import torch as th

from sb3_meta import MAML, AdaptiveThreads
from sb3_meta.cli import main
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.common.episodes import collect_episodes
from sb3_meta.common.threads import CpuShare, threads_for_free_cores, torch_threads
from tests.conftest import SMALL, small_env


@pytest.mark.parametrize(
    ("others", "cores", "max_threads", "expected"),
    [
        (0.0, 2, 2, 2),
        (0.2, 2, 2, 2),
        (0.4, 2, 2, 1),
        (0.67, 2, 2, 1),
        (1.0, 2, 2, 1),
        (2.0, 2, 2, 1),
        (1.0, 8, 8, 7),
        (0.0, 8, 4, 4),
    ],
)
def test_threads_for_the_cores_others_leave(others, cores, max_threads, expected):
    # 0.67: what another process gets of a core while two spinning threads share two cores with it.
    assert threads_for_free_cores(others, cores, max_threads) == expected


def test_cpu_share_sees_no_other_process_in_its_own_work():
    share = CpuShare()
    total = 0
    for value in range(2_000_000):  # this process's own CPU time is not the others'
        total += value
    measured = share.measure()
    if measured is not None:
        assert 0.0 <= measured < 2.0


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores to choose between 1 and 2 threads")
def test_adaptive_threads_follow_the_load_each_iteration(monkeypatch):
    loads = iter([0.0, 1.0, 1.0, 0.0, 0.0])
    monkeypatch.setattr(CpuShare, "measure", lambda self: next(loads))
    previous = th.get_num_threads()
    try:
        adaptive = AdaptiveThreads(max_threads=2, probe_seconds=0.0)
        model = MAML("MlpPolicy", small_env(), seed=0, device="cpu", **SMALL)
        model.learn(10**6, callback=[adaptive, StopTrainingOnMaxIterations(4)])
        assert adaptive.history[:4] == [2, 1, 1, 2]  # (a fifth iteration starts and is cancelled by the stop)
    finally:
        th.set_num_threads(previous)
    with pytest.raises(ValueError, match="max_threads"):
        AdaptiveThreads(max_threads=0)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores to choose between 1 and 2 threads")
def test_train_adapts_its_threads_by_default_and_logs_them(tmp_path, monkeypatch):
    monkeypatch.setattr(CpuShare, "measure", lambda self: 1.0)  # another process holds a core
    previous = th.get_num_threads()
    th.set_num_threads(2)
    try:
        args = ["train", "--env-kwargs", '{"max_episode_steps": 5}', "--meta-batch-size", "2", "--fast-batch-size", "2"]
        assert main([*args, "--iterations", "2", "--run-dir", str(tmp_path / "auto"), "--verbose", "0"]) == 0
        assert (
            main([*args, "--iterations", "2", "--threads", "2", "--run-dir", str(tmp_path / "fixed"), "--verbose", "0"]) == 0
        )
    finally:
        th.set_num_threads(previous)
    for name, threads in (("auto", "1"), ("fixed", "2")):
        rows = list(csv.DictReader((tmp_path / name / "progress.csv").open()))
        assert [row["time/torch_threads"] for row in rows] == [threads, threads]


class _RecordingVecEnv:
    """Wraps a vec env and records torch's thread count at each step."""

    def __init__(self, vec_env):
        self._vec_env = vec_env
        self.threads_seen = []

    def __getattr__(self, name):
        return getattr(self._vec_env, name)

    def step(self, actions):
        self.threads_seen.append(th.get_num_threads())
        return self._vec_env.step(actions)


@pytest.mark.parametrize(("policy_threads", "expected"), [(None, 1), (2, 2)])
def test_the_policy_runs_on_its_own_threads_during_a_collection(policy_threads, expected):
    # One thread by default, whatever the count outside: actions independent of threads and of the step's cores.
    model = MAML("MlpPolicy", small_env(), **SMALL)
    vec_env = _RecordingVecEnv(model.collection_env)
    kwargs = {} if policy_threads is None else {"policy_threads": policy_threads}
    with torch_threads(3):
        batch = collect_episodes(vec_env, model.policy_fn(), np.zeros((2, 2)), 2, th.Generator().manual_seed(0), **kwargs)
        assert batch is not None
        assert set(vec_env.threads_seen) == {expected}
        assert th.get_num_threads() == 3  # restored


def test_torch_threads_restores_the_count_after_an_error():
    before = th.get_num_threads()
    with pytest.raises(KeyError), torch_threads(before + 1):
        assert th.get_num_threads() == before + 1
        raise KeyError("inside")
    assert th.get_num_threads() == before
