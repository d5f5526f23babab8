from sb3_meta.envs.navigation import BatchedNavigation2D, Navigation2DEnv
from sb3_meta.envs.subproc_task_vec_env import SubprocTaskVecEnv, WorkerError
from sb3_meta.envs.task_space import TaskEnv, check_task, check_tasks, get_task, get_task_env, is_task_env, set_task
from sb3_meta.envs.vec_env_choice import make_task_vec_env
from sb3_meta.envs.vec_task_env import (
    BatchStepTaskVecEnv,
    SequentialTaskVecEnv,
    TaskVecEnv,
    find_horizon,
    make_in_process_vec_env,
)

__all__ = [
    "BatchStepTaskVecEnv",
    "BatchedNavigation2D",
    "Navigation2DEnv",
    "SequentialTaskVecEnv",
    "SubprocTaskVecEnv",
    "TaskEnv",
    "TaskVecEnv",
    "WorkerError",
    "check_task",
    "check_tasks",
    "find_horizon",
    "get_task",
    "get_task_env",
    "is_task_env",
    "make_in_process_vec_env",
    "make_task_vec_env",
    "set_task",
]
