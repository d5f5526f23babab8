# Paper Fig. 3: navigation-uniform's grid with Meta-ADR's learned curriculum, in both configurations: the package
# default ("meta-adr") and the official ADR code's settings ("meta-adr-adr-defaults"). Its report also reads the
# runs of navigation-uniform (in the sibling folder) to compare against uniform sampling.
name: navigation-meta-adr
description: >-
  Fig. 3: the same grid as navigation-uniform with Meta-ADR (the package default and the ADR code's defaults),
  compared with uniform sampling.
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
  - meta-adr
  - meta-adr-adr-defaults
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
report:
  include: [navigation-uniform]
  # The same thresholds as navigation-uniform (see there). Meta-ADR's training tasks are its proposals, not uniform
  # goals, so its training return is measured on a different task mix.
  converged_threshold: {pm0.3: -11.48, pm0.5: -19.13, pm1.0: -38.26, pm2.0: -76.52}
  converged_window: 10
  claims:
    - {claim: "Meta-ADR generalizes better in distribution", kind: better, sampler: meta-adr, baseline: uniform, metric: in_post_mean}
    - {claim: "Meta-ADR generalizes better out of distribution", kind: better, sampler: meta-adr, baseline: uniform, metric: out_post_mean}
    - {claim: "Meta-ADR reduces the seed-to-seed variance", kind: lower_seed_std, sampler: meta-adr, baseline: uniform}
    - {claim: "Meta-ADR (ADR defaults) generalizes better in distribution", kind: better, sampler: meta-adr-adr-defaults, baseline: uniform, metric: in_post_mean}
    - {claim: "Meta-ADR (ADR defaults) generalizes better out of distribution", kind: better, sampler: meta-adr-adr-defaults, baseline: uniform, metric: out_post_mean}
    - {claim: "Meta-ADR (ADR defaults) reduces the seed-to-seed variance", kind: lower_seed_std, sampler: meta-adr-adr-defaults, baseline: uniform}
