# Paper Fig. 6: Ant-Navigation (goal positions), uniform vs Meta-ADR, on the standard training box [-3, 3]^2 (the
# paper names no other box), five seeds, 200 meta-iterations; the final policy adapted with one inner step on
# each goal of the [-7, 7]^2 grid with 0.5 spacing (841 goals: the evaluation alone is 841 x 20 x 2 episodes).
# MAML and env settings: the env family's preset (meta-batch 40, 20 episodes, horizon 100, action scale 10).
name: ant-navigation
description: >-
  Fig. 6: Ant-Navigation, goals uniform in [-3, 3]^2 vs Meta-ADR, 5 seeds, 200 iterations, evaluated on the
  [-7, 7]^2 goal grid with 0.5 spacing.
base:
  env: sb3_meta/AntNavigation-v0
  iterations: 200
  checkpoint_freq: 5
  evaluation: {low: -7.0, high: 7.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: pm3, env_kwargs: {task_low: -3.0, task_high: 3.0}}
samplers:
  - uniform
  - meta-adr
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
