# A cut of the package's ant-navigation (Fig. 6) to measure what an Ant-Navigation run costs in a sweep, its
# 841-goal evaluation included (the package's figure is an estimate): one seed and 1 meta-iteration instead of
# five seeds and 200. Its numbers are no test of the paper's claims.
#     sb3-meta sweep benchmarks/configs/ant-navigation-short.yaml --workers 2 --output runs/sweeps/ant-navigation-short
name: ant-navigation-short
description: ant-navigation cut to 1 seed, 1 iteration, with the full evaluation (cost measurement; not a reproduction).
base:
  env: sb3_meta/AntNavigation-v0
  iterations: 1
  checkpoint_freq: 1
  evaluation: {low: -7.0, high: 7.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: pm3, env_kwargs: {task_low: -3.0, task_high: 3.0}}
samplers:
  - uniform
  - meta-adr
seeds: [0]
resources: {cpus_per_run: 1}
