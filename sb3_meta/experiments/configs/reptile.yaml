# Issue 33's Navigation2D results: Reptile-PPO against MAML-TRPO at equal environment steps, and uniform against
# Meta-ADR under Reptile, on the +-0.5 box, 3 seeds, 200 meta-iterations each, evaluated after adaptation on the
# 9 x 9 goal grid (MAML: one inner step; Reptile: one PPO update per goal).
#
# Equal steps: MAML at the reference settings collects 20 tasks x 20 episodes x 100 steps x 2 phases = 80,000 steps
# an iteration; Reptile 20 tasks x 10 episodes x 100 steps x 2 phases (the samplers' episodes) + 20 tasks x one PPO
# update of 200 steps on 10 env copies = 80,000 (benchmarks/reptile_iteration.py).
# Cost on a 2-core machine, two runs side by side on one thread each (from benchmarks/results/reptile/iteration.txt,
# measured on 2 threads alone: MAML 0.55 s, this Reptile 2.19 s an iteration; about twice that on one thread):
# 3 MAML runs x 200 x ~1.1 s + 6 Reptile runs x 200 x ~4.4 s, two at a time: about 0.9 hour, and the evaluations.
# `sb3-meta sweep --list` prices every run at MAML's Navigation2D rate, which underestimates the Reptile runs.
name: reptile
description: >-
  Reptile against MAML (no paper figure): Reptile-PPO vs MAML-TRPO at equal environment steps, and uniform vs
  Meta-ADR under Reptile, Navigation2D +-0.5, 3 seeds, 200 iterations, evaluated on the 9 x 9 goal grid after one adaptation step.
base:
  env: sb3_meta/Navigation2D-v0
  env_kwargs: {task_low: -0.5, task_high: 0.5}
  maml_kwargs: {meta_batch_size: 20, fast_batch_size: 20}
  reptile_kwargs:
    inner_algorithm: ppo
    inner_kwargs: {n_steps: 200, batch_size: 500, n_epochs: 4}
    n_inner_updates: 1
    n_inner_envs: 10
    meta_batch_size: 20
    n_episodes: 10
    meta_step_size: 0.1
  iterations: 200
  checkpoint_freq: 10
  evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: pm0.5, env_kwargs: {task_low: -0.5, task_high: 0.5}}
samplers:
  - {label: maml-uniform, sampler: uniform}
  - {label: reptile-uniform, sampler: uniform, algorithm: reptile}
  - {label: reptile-meta-adr, sampler: meta-adr, algorithm: reptile}
seeds: [0, 1, 2]
resources: {cpus_per_run: 1}
report:
  claims:
    - {claim: "Reptile-PPO is better than MAML-TRPO in distribution (equal steps)", kind: better, sampler: reptile-uniform, baseline: maml-uniform, metric: in_post_mean}
    - {claim: "Meta-ADR is better than uniform under Reptile, in distribution", kind: better, sampler: reptile-meta-adr, baseline: reptile-uniform, metric: in_post_mean}
    - {claim: "Meta-ADR is better than uniform under Reptile, out of distribution", kind: better, sampler: reptile-meta-adr, baseline: reptile-uniform, metric: out_post_mean}
