# A tiny grid for the tests and for trying the sweep machinery: 2 distributions x 2 samplers x 2 seeds, 3
# meta-iterations each of 2 tasks x 2 episodes on a 5-step Navigation2D, evaluated on a 3 x 3 goal grid.
name: tiny
description: Test grid (2 x 2 x 2 runs, 3 iterations, 5-step Navigation2D); its numbers mean nothing.
base:
  env: sb3_meta/Navigation2D-v0
  env_kwargs: {max_episode_steps: 5}
  maml_kwargs: {meta_batch_size: 2, fast_batch_size: 2}
  iterations: 3
  checkpoint_freq: 1
  evaluation: {low: -1.0, high: 1.0, step: 1.0, n_episodes: 2, n_steps: 1, seed: 0}
distributions:
  - {label: pm0.5, env_kwargs: {task_low: -0.5, task_high: 0.5}}
  - {label: pm1.0, env_kwargs: {task_low: -1.0, task_high: 1.0}}
samplers:
  - uniform
  - {label: meta-adr, sampler: meta-adr, sampler_kwargs: {n_particles: 2, rollout_length: 1}}
seeds: [0, 1]
resources: {cpus_per_run: 1}
report:
  converged_threshold: {pm0.5: -2.0, pm1.0: -4.0}
  converged_window: 2
  claims:
    - {claim: "uniform pm0.5 converges on 2 of 2 seeds", kind: converged, distribution: pm0.5, sampler: uniform, expected: 2}
    - {claim: "Meta-ADR is better in distribution", kind: better, sampler: meta-adr, baseline: uniform, metric: in_post_mean}
    - {claim: "Meta-ADR varies less between seeds", kind: lower_seed_std, sampler: meta-adr, baseline: uniform}
