# The outer step rewritten (issue 18 item 3) computes the same step: the learning result of the code before and
# after, 3 seeds x 100 iterations on Navigation2D +-0.5 with uniform tasks, evaluated on the 81-goal grid. Run it
# once with each code version and compare the grids' means with the seeds' spread
# (benchmarks/results/outer-step-check/README.md has the commands).
# It keeps the keys' names from before 0.2.0 (num_inner_steps, num_steps), which the code after reads too (with a
# DeprecationWarning), so that both code versions run this one file.
name: outer-step-check
description: Navigation2D +-0.5, uniform, 3 seeds x 100 iterations, the 81-goal grid (the outer step before and after).
base:
  env: sb3_meta/Navigation2D-v0
  maml_kwargs: {meta_batch_size: 20, fast_batch_size: 20, fast_lr: 0.1, num_inner_steps: 1, target_kl: 0.01}
  iterations: 100
  checkpoint_freq: 20
  evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, num_steps: 1, seed: 0}
distributions:
  - {label: pm0.5, env_kwargs: {task_low: -0.5, task_high: 0.5}}
samplers:
  - uniform
seeds: [0, 1, 2]
resources: {cpus_per_run: 1}
