"""MAML-TRPO with the Meta-ADR learned curriculum on 2D navigation, with a plot of where the particles proposed
tasks and an evaluation on the paper's 9 x 9 goal grid.

    python examples/meta_adr_navigation.py
"""

import gymnasium as gym

import sb3_meta
from sb3_meta import MAML, MetaADR, StopTrainingOnMaxIterations, evaluate_adaptation, task_grid
from sb3_meta.common.plotting import plot_curriculum

env = gym.make("sb3_meta/Navigation2D-v0")  # goals in [-0.5, 0.5]^2: the box the particles explore
model = MAML("MlpPolicy", env, sampler=MetaADR(n_particles=10, rollout_length=5), seed=0, verbose=1)
model.learn(total_timesteps=10_000_000, callback=StopTrainingOnMaxIterations(100), progress_bar=True)
model.save("runs/meta_adr_example/model.zip")
plot_curriculum(model, path="runs/meta_adr_example/curriculum.png")

results = evaluate_adaptation(model, env, task_grid(-2.0, 2.0, 0.5), n_episodes=20, n_steps=1, seed=0)
results.save("runs/meta_adr_example/grid.csv")
for key, value in results.summary().items():
    print(f"{key:24s} {value:8.2f}")
print(f"sb3-meta {sb3_meta.__version__}: results in runs/meta_adr_example/")
