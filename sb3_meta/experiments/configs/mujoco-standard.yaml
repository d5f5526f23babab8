# The MAML paper's MuJoCo protocol (Finn et al. 2017, Sec. 5.3 and Fig. 5) on the field's standard tasks:
# HalfCheetah-Direction (forward/backward), HalfCheetah-Velocity (speeds in [0, 2]) and Ant-Direction, with the
# families' presets (40 tasks x 20 episodes, horizon 100, (64, 64) tanh policy, action scale 10, fast_lr 0.1).
# Methods: MAML, and the paper's "pretrained" baseline: one policy trained with the same TRPO step on the whole task
# distribution as a single task (n_inner_steps: 0, as many policy updates as MAML's meta-iterations, each on
# 40 x 20 episodes). Random initialisation needs no training; benchmarks/mujoco_standard.py evaluates all three
# after 0-3 inner steps on fresh episodes and draws Fig. 5.
name: mujoco-standard
description: >-
  MAML paper Sec. 5.3 / Fig. 5: HalfCheetah-Direction, HalfCheetah-Velocity (3 seeds) and Ant-Direction (1 seed),
  200 iterations, MAML and the pretrained (joint-training) baseline, evaluated with one inner step.
base:
  env: sb3_meta/HalfCheetahDirection-v0
  iterations: 200
  checkpoint_freq: 10
  evaluation: {tasks: [[-1.0], [1.0]], n_episodes: 20, n_steps: 1, seed: 1000}
distributions:
  - {label: half-cheetah-direction, env: sb3_meta/HalfCheetahDirection-v0}
  - label: half-cheetah-velocity
    env: sb3_meta/HalfCheetahVelocity-v0
    evaluation: {low: 0.0, high: 2.0, step: 0.25, n_episodes: 20, n_steps: 1, seed: 1000}
  - {label: ant-direction, env: sb3_meta/AntDirection-v0, seeds: [0]}
samplers:
  - {label: maml, sampler: preset}
  - {label: pretrained, sampler: preset, maml_kwargs: {n_inner_steps: 0}}
seeds: [0, 1, 2]
resources: {cpus_per_run: 1}
