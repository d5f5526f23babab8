# A cut of the package's humanoid-direction (Tables 1-2, Fig. 7/8) to measure what a Humanoid run costs in a
# sweep (the package's figure is an estimate): one distribution (0-360 degrees), one seed, 3 meta-iterations
# instead of five distributions, five seeds and 200. Its numbers are no test of the paper's claims.
#     sb3-meta sweep benchmarks/configs/humanoid-direction-short.yaml --workers 2 --output runs/sweeps/humanoid-direction-short
name: humanoid-direction-short
description: humanoid-direction cut to 0-360 degrees, 1 seed, 3 iterations (cost measurement; not a reproduction).
base:
  env: sb3_meta/HumanoidDirection-v0
  iterations: 3
  checkpoint_freq: 1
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
samplers:
  - uniform
  - meta-adr
seeds: [0]
resources: {cpus_per_run: 1}
report:
  tables:
    - name: table1
      tasks: [[0.0], [0.523599], [1.047198]]
      labels: [theta=0, theta=30, theta=60]
    - name: table2
      tasks: [[3.141593], [5.759587], [5.235988]]
      labels: [theta=180, theta=330, theta=300]
