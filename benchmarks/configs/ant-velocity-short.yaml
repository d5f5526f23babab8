# A cut of the package's ant-velocity (Fig. 5) that fits one sitting on the 2-core machine: one seed and 10
# meta-iterations instead of five seeds and 200. It measures what a MuJoCo run costs in a sweep (the package
# estimate is 45 s per iteration) and runs the MuJoCo path of sweep and report end to end. Ten iterations are
# about 5% of the paper's budget: its numbers are no test of Fig. 5's claims.
#     sb3-meta sweep benchmarks/configs/ant-velocity-short.yaml --workers 2 --output runs/sweeps/ant-velocity-short
name: ant-velocity-short
description: >-
  ant-velocity cut to 1 seed and 10 iterations (cost measurement and MuJoCo smoke run; not a reproduction).
base:
  env: sb3_meta/AntVelocity-v0
  iterations: 10
  checkpoint_freq: 5
  evaluation: {low: 0.0, high: 5.0, step: 0.25, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: v0-3, env_kwargs: {task_low: 0.0, task_high: 3.0}}
  - {label: v0-5, env_kwargs: {task_low: 0.0, task_high: 5.0}}
samplers:
  - uniform
  - meta-adr
seeds: [0]
resources: {cpus_per_run: 1}
