# Paper Tables 1-2 and Fig. 7/8: Humanoid-Direction-2D, the heading theta (radians) drawn from five training
# ranges, uniform vs Meta-ADR, five seeds, 200 meta-iterations; the final policy adapted with one inner step on
# every 30 degrees of the circle (so the tables' headings 0, 30, 60, 180, 300 and 330 degrees are among them).
# MAML and env settings: the env family's preset (meta-batch 40, 20 episodes, horizon 100, action scale 10).
name: humanoid-direction
description: >-
  Tables 1-2 and Fig. 7/8: Humanoid-Direction with p(tau) in 0-360, 0-60, 0-180, 300-360, 180-360 degrees,
  uniform vs Meta-ADR, 5 seeds, 200 iterations, evaluated every 30 degrees; negative-adaptation correlation.
base:
  env: sb3_meta/HumanoidDirection-v0
  iterations: 200
  checkpoint_freq: 5
  evaluation:
    n_episodes: 20
    n_steps: 1
    seed: 0
    tasks:
      - [0.0]  # 0 deg
      - [0.523599]  # 30 deg
      - [1.047198]  # 60 deg
      - [1.570796]  # 90 deg
      - [2.094395]  # 120 deg
      - [2.617994]  # 150 deg
      - [3.141593]  # 180 deg
      - [3.665191]  # 210 deg
      - [4.18879]  # 240 deg
      - [4.712389]  # 270 deg
      - [5.235988]  # 300 deg
      - [5.759587]  # 330 deg
distributions:
  - {label: deg0-360, env_kwargs: {task_low: 0.0, task_high: 6.283185}}
  - {label: deg0-60, env_kwargs: {task_low: 0.0, task_high: 1.047198}}
  - {label: deg0-180, env_kwargs: {task_low: 0.0, task_high: 3.141593}}
  - {label: deg300-360, env_kwargs: {task_low: 5.235988, task_high: 6.283185}}
  - {label: deg180-360, env_kwargs: {task_low: 3.141593, task_high: 6.283185}}
samplers:
  - uniform
  - meta-adr
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
report:
  tables:
    - name: table1
      tasks: [[0.0], [0.523599], [1.047198]]
      labels: [theta=0, theta=30, theta=60]
    - name: table2
      tasks: [[3.141593], [5.759587], [5.235988]]
      labels: [theta=180, theta=330, theta=300]
