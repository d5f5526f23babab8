# Paper Fig. 2 (mean over seeds) and the per-seed figure of Sec. 5.3.1: MAML-TRPO with uniform goals on
# 2D-Navigation-Dense, four training boxes, five seeds, the final policy after 200 meta-iterations adapted with one
# inner step on each goal of the 9 x 9 grid {-2, -1.5, ..., 2}^2. Reference hyperparameters (pytorch-maml-rl).
name: navigation-uniform
description: >-
  Fig. 2 and the per-seed figure: uniform goals in boxes +-0.3, +-0.5, +-1.0, +-2.0, 5 seeds, 200 iterations,
  final policy after one step on the 9 x 9 goal grid [-2, 2]^2.
base:
  env: sb3_meta/Navigation2D-v0
  maml_kwargs: {meta_batch_size: 20, fast_batch_size: 20, fast_lr: 0.1, n_inner_steps: 1, target_kl: 0.01}
  iterations: 200
  checkpoint_freq: 10
  evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: pm0.3, env_kwargs: {task_low: -0.3, task_high: 0.3}}
  - {label: pm0.5, env_kwargs: {task_low: -0.5, task_high: 0.5}}
  - {label: pm1.0, env_kwargs: {task_low: -1.0, task_high: 1.0}}
  - {label: pm2.0, env_kwargs: {task_low: -2.0, task_high: 2.0}}
samplers:
  - uniform
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
report:
  # Half the return of standing still at the start: with horizon 100 that is -100 ||g|| per goal g, whose mean over
  # goals uniform in [-b, b]^2 is -76.52 b (mean distance 0.7652 b). Fixed before any run, not fitted to the paper.
  converged_threshold: {pm0.3: -11.48, pm0.5: -19.13, pm1.0: -38.26, pm2.0: -76.52}
  converged_window: 10
  claims:
    - {claim: "uniform +-0.3 converges on 3 of 5 seeds", kind: converged, distribution: pm0.3, sampler: uniform, expected: 3}
    - {claim: "uniform +-0.5 converges on 5 of 5 seeds", kind: converged, distribution: pm0.5, sampler: uniform, expected: 5}
    - {claim: "uniform +-1.0 converges on 2 of 5 seeds", kind: converged, distribution: pm1.0, sampler: uniform, expected: 2}
    - {claim: "uniform +-2.0 converges on 1 of 5 seeds", kind: converged, distribution: pm2.0, sampler: uniform, expected: 1}
