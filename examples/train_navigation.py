"""Meta-train MAML-TRPO on 2D navigation, then look at adaptation on the paper's 9 x 9 goal grid.

python examples/train_navigation.py
"""

import gymnasium as gym

import sb3_meta
from sb3_meta import MAML, StopTrainingOnMaxIterations, Uniform, evaluate_adaptation, task_grid

env = gym.make("sb3_meta/Navigation2D-v0")  # training goals U[-0.5, 0.5]^2, horizon 100
model = MAML("MlpPolicy", env, sampler=Uniform(), seed=0, verbose=1)
model.learn(total_timesteps=10_000_000, callback=StopTrainingOnMaxIterations(100), progress_bar=True)
model.save("runs/example/model.zip")

results = evaluate_adaptation(model, env, task_grid(-2.0, 2.0, 0.5), n_episodes=20, n_steps=1, seed=0)
results.save("runs/example/grid.csv")
for key, value in results.summary().items():
    print(f"{key:24s} {value:8.2f}")
print(f"sb3-meta {sb3_meta.__version__}: results in runs/example/")
