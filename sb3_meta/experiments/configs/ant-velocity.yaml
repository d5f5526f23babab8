# Paper Fig. 5: Ant-Velocity with target speeds from [0, 3] (the standard range) and [0, 5], uniform vs Meta-ADR,
# five seeds, 200 meta-iterations; the final policy adapted with one inner step on speeds 0, 0.25, ..., 5.
# MAML and env settings: the env family's preset (meta-batch 40, 20 episodes, horizon 100, action scale 10).
name: ant-velocity
description: >-
  Fig. 5: Ant-Velocity with v in [0, 3] and [0, 5], uniform vs Meta-ADR, 5 seeds, 200 iterations, evaluated on
  speeds 0 to 5 every 0.25.
base:
  env: sb3_meta/AntVelocity-v0
  iterations: 200
  checkpoint_freq: 5
  evaluation: {low: 0.0, high: 5.0, step: 0.25, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: v0-3, env_kwargs: {task_low: 0.0, task_high: 3.0}}
  - {label: v0-5, env_kwargs: {task_low: 0.0, task_high: 5.0}}
samplers:
  - uniform
  - meta-adr
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
