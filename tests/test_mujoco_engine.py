"""The mujoco.batch engine as MAML uses it: any thread count trains identically and as the process path does, no
process is started (a script on stdin trains), Ctrl-C stops sampling at once, bad arguments are named."""

import os
import signal
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_meta import MAML
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations
from sb3_meta.envs import SubprocTaskVecEnv

pytest.importorskip("mujoco")

from sb3_meta.envs.mujoco.batch_vec_env import MujocoBatchTaskVecEnv  # noqa: E402 (needs mujoco)
from tests.vec_env_helpers import python_process  # noqa: E402


def _children(pid: int) -> set[int]:
    found: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found |= {int(child) for child in (task / "children").read_text().split()}
        except FileNotFoundError:
            continue
    return found


def _ant_parameters(**maml_kwargs) -> dict[str, th.Tensor]:
    # A narrow healthy range makes episodes end early, at different steps.
    env = gym.make("sb3_meta/AntVelocity-v0", max_episode_steps=8, healthy_z_range=(0.45, 1.0))
    model = MAML("MlpPolicy", env, meta_batch_size=3, fast_batch_size=2, seed=0, device="cpu", **maml_kwargs)
    model.learn(10**6, callback=StopTrainingOnMaxIterations(2))
    assert model.n_iterations == 2
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def test_seeded_maml_is_identical_for_any_thread_count_and_on_the_process_path(deterministic_torch):
    one, two = _ant_parameters(n_workers=1), _ant_parameters(n_workers=2)
    processes = _ant_parameters(n_workers=2, vec_env_cls=SubprocTaskVecEnv)
    for name, value in one.items():
        th.testing.assert_close(value, two[name], rtol=0, atol=0, msg=name)
        th.testing.assert_close(value, processes[name], rtol=0, atol=0, msg=name)


def test_maml_collects_mujoco_families_with_the_engine_on_n_workers_threads():
    env = gym.make("sb3_meta/HalfCheetahDirection-v0", max_episode_steps=5)
    for n_workers, threads in ((1, 1), (2, 2), (None, len(os.sched_getaffinity(0)))):
        vec_env = MAML("MlpPolicy", env, n_workers=n_workers, _init_setup_model=False).make_collection_env(env)
        assert isinstance(vec_env, MujocoBatchTaskVecEnv) and vec_env.n_threads == threads
    wrapped = gym.wrappers.TransformReward(env, lambda reward: 2 * reward)  # changes steps: not for the engine
    with pytest.raises(ValueError, match="cannot be stepped in a mujoco.batch"):
        MujocoBatchTaskVecEnv(wrapped, 5)
    with pytest.raises(ValueError, match="n_threads must be an integer >= 1"):
        MujocoBatchTaskVecEnv(env, 5, n_threads=0)
    engine = MujocoBatchTaskVecEnv(env, 5)
    with pytest.raises(RuntimeError, match="reset"):
        engine.step(np.zeros((1, 6)))
    engine.reset(np.array([[1.0], [-1.0]]), seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 6\)"):
        engine.step(np.zeros((3, 6)))


_STDIN_SCRIPT = """
import multiprocessing
from stable_baselines3.common.callbacks import BaseCallback
from sb3_meta import MAML
from sb3_meta.common.callbacks import StopTrainingOnMaxIterations

class Ready(BaseCallback):
    def _on_step(self):
        if self.n_calls == 50:
            print("SAMPLING", flush=True)  # the test looks for child processes while sampling goes on
        return True

model = MAML("MlpPolicy", "sb3_meta/AntVelocity-v0", n_workers=2, meta_batch_size=2, fast_batch_size=2, seed=0)
model.learn(10**6, callback=[Ready(), StopTrainingOnMaxIterations(1)])
print("TRAINED", model.n_iterations, len(multiprocessing.active_children()), flush=True)
"""


def test_a_script_read_from_stdin_trains_and_starts_no_process():
    with python_process("-", stdin=subprocess.PIPE) as process:
        process.stdin.write(_STDIN_SCRIPT)
        process.stdin.close()  # python - runs the script once its input ends
        assert process.stdout.readline().strip() == "SAMPLING", process.stderr.read()
        assert _children(process.pid) == set()
        stdout = process.stdout.read()
        process.wait(timeout=120)
        stderr = process.stderr.read()
    assert process.returncode == 0, stderr
    assert stdout.split() == ["TRAINED", "1", "0"]


_CTRL_C_SCRIPT = """
import os
import signal
import threading
from stable_baselines3.common.callbacks import BaseCallback
from sb3_meta import MAML

class Ready(BaseCallback):
    def _on_step(self):
        if self.n_calls == 5:
            print("READY", flush=True)
        return True

# A shell's background job (`cmd &`) inherits SIGINT ignored, and Python then installs no handler: set it.
signal.signal(signal.SIGINT, signal.default_int_handler)
# The signal's C handler writes to this pipe as the signal arrives, wherever the main thread is (in the engine's C
# step included): a thread waiting on it notes how many batch steps were done by then.
read_end, write_end = os.pipe()
os.set_blocking(write_end, False)
signal.set_wakeup_fd(write_end)
ready, steps_at_signal = Ready(), []
watcher = threading.Thread(target=lambda: (os.read(read_end, 1), steps_at_signal.append(ready.n_calls)), daemon=True)
watcher.start()
model = MAML("MlpPolicy", "sb3_meta/HumanoidDirection-v0", n_workers=2, meta_batch_size=10, fast_batch_size=4)
try:
    model.learn(10**9, callback=ready)
except KeyboardInterrupt:
    watcher.join(timeout=30)
    print("STOPPED", ready.n_calls - steps_at_signal[0], flush=True)
"""


def test_ctrl_c_stops_engine_sampling_in_the_batch_step_it_arrives_in(tmp_path):
    script = tmp_path / "sample_forever.py"
    script.write_text(_CTRL_C_SCRIPT)
    with python_process(str(script)) as process:
        assert process.stdout.readline().strip() == "READY", process.stderr.read()
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    words = stdout.split()
    assert words[0] == "STOPPED", stderr
    # Batch steps done after the signal arrived: none once the step it came in has returned (a phase has 100).
    assert int(words[1]) <= 1, stdout
