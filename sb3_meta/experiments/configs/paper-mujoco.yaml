# The paper's MuJoCo experiments on one 2-core machine (issue 31): Ant-Velocity at the paper's scale, then
# Ant-Navigation cut to 2 seeds and 100 iterations and Humanoid-Direction to 2 seeds and 60 iterations. MAML and env settings: each family's
# preset (meta-batch 40, 20 episodes, horizon 100, action scale 10); uniform vs Meta-ADR (the preset's particles).
#
# Plan and cost, measured on this 2-core machine with mujoco 4.2 (benchmarks/mujoco_costs.py, two runs side by side,
# one torch thread and one physics thread each; benchmarks/results/mujoco_costs.txt), about 18 hours in all:
#   Ant-Velocity       2 ranges x 2 samplers x 5 seeds x 200 iterations = 4000 x 23.0 s / 2 runs at a time = 12.8 h
#   Ant-Navigation     1 box    x 2 samplers x 2 seeds x 100 iterations =  400 x 24.5 s / 2 = 1.4 h, and the
#                      841-goal evaluation (0.5 spacing: 3.4 million steps, about 8 min a run) 0.3 h
#   Humanoid-Direction 3 ranges x 2 samplers x 2 seeds x 100 iterations = 1200 x 16.0 s / 2 = 2.7 h while the
#                      humanoids fall early (53,000 steps an iteration), up to about twice that if they stay up
#   evaluations: Ant-Velocity's 21 speeds and its learning curves (21 x 6 speeds): about 4 iterations a run (2%)
# Re-measured on 2026-12-25 from the first 8 Ant-Velocity runs' progress.csv (the sweep sharing the machine with
# other work, as it does over the sessions it spans): a median of 23-35 s an iteration, about 1.3x the plan's 23.0 s,
# so the plan above comes to about 23 h. The issue's first cut applies: Humanoid-Direction 100 -> 60 iterations
# (its floor; 720 x 16.0 s x 1.3 / 2 = 2.1 h), which brings the whole to about 20 h at that pace. Ant-Velocity
# keeps its 5 seeds (the second cut), to be re-costed when the Humanoid runs have measured their own pace.
# Runs go in this order (distributions slowest), so Ant-Velocity finishes first.
name: paper-mujoco
description: >-
  The paper's MuJoCo section on one machine: Ant-Velocity (v in [0, 3] and [0, 5], 5 seeds, 200 iterations, per-speed
  learning curves), Ant-Navigation ([-3, 3]^2, 2 seeds, 100 iterations, the [-7, 7]^2 grid) and Humanoid-Direction
  (0-360, 0-180 and 180-360 degrees, 2 seeds, 60 iterations), uniform vs Meta-ADR.
base:
  env: sb3_meta/AntVelocity-v0
  iterations: 200
  checkpoint_freq: 5
  evaluation: {low: 0.0, high: 5.0, step: 0.25, n_episodes: 20, n_steps: 1, seed: 0}
  learning_curves: {every: 10, low: 0.0, high: 5.0, step: 1.0, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: antvel-v0-3, env_kwargs: {task_low: 0.0, task_high: 3.0}}
  - {label: antvel-v0-5, env_kwargs: {task_low: 0.0, task_high: 5.0}}
  - label: antnav-pm3
    env: sb3_meta/AntNavigation-v0
    env_kwargs: {task_low: -3.0, task_high: 3.0}
    iterations: 100
    seeds: [0, 1]
    evaluation: {low: -7.0, high: 7.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
    learning_curves: null
  - &humanoid
    label: humanoid-deg0-360
    env: sb3_meta/HumanoidDirection-v0
    env_kwargs: {task_low: 0.0, task_high: 6.283185}
    iterations: 60
    seeds: [0, 1]
    learning_curves: null
    evaluation:
      n_episodes: 20
      n_steps: 1
      seed: 0
      tasks: [[0.0], [0.523599], [1.047198], [1.570796], [2.094395], [2.617994], [3.141593], [3.665191], [4.18879],
              [4.712389], [5.235988], [5.759587]]  # every 30 degrees
  - {<<: *humanoid, label: humanoid-deg0-180, env_kwargs: {task_low: 0.0, task_high: 3.141593}}
  - {<<: *humanoid, label: humanoid-deg180-360, env_kwargs: {task_low: 3.141593, task_high: 6.283185}}
samplers:
  - uniform
  - meta-adr
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
report:
  # Equivalence margins, fixed before any result: 10 return units over a 100-step episode, i.e. 0.1 m/s of mean
  # speed error for Ant-Velocity and 0.1 m of mean L1 distance to the goal for Ant-Navigation (their task terms are
  # -|v - v*| and -||xy - goal||_1 per step). Humanoid and Ant-Navigation have 2 seeds a side, which gets no
  # interval over seeds (3 are needed): their claims over seeds can only say "not significant".
  claims:
    - claim: "Ant-Velocity [0, 3]: Meta-ADR and uniform do not differ (the paper: an insignificant improvement)"
      kind: no_difference
      sampler: meta-adr
      baseline: uniform
      margin: 10.0
      distributions: [antvel-v0-3]
    - claim: "Ant-Velocity [0, 5]: Meta-ADR and uniform do not differ"
      kind: no_difference
      sampler: meta-adr
      baseline: uniform
      margin: 10.0
      distributions: [antvel-v0-5]
    - claim: "Ant-Velocity: the training range changes the result on the same evaluated speeds ([0, 3] vs [0, 5])"
      kind: distributions_differ
      distributions: [antvel-v0-3, antvel-v0-5]
    - claim: "Ant-Velocity: the best speeds are near 0 (speeds 0-0.5 beat the others)"
      kind: best_near
      near: 0.0
      within: 0.5
      distributions: [antvel-v0-3, antvel-v0-5]
    - claim: "Ant-Velocity: out-of-distribution speeds near 0 beat in-distribution high speeds"
      kind: best_near
      near: 0.0
      within: 0.5
      out_of_distribution: true
      distributions: [antvel-v0-3, antvel-v0-5]
    - claim: "Ant-Velocity: only the low speeds' learning curves rise (v = 0, 1 rise; v = 3, 4, 5 do not)"
      kind: trend
      rising: [[0.0], [1.0]]
      not_rising: [[3.0], [4.0], [5.0]]
      distributions: [antvel-v0-3, antvel-v0-5]
    - claim: "Ant-Velocity [0, 5]: Meta-ADR's seed-to-seed spread is lower"
      kind: lower_spread
      sampler: meta-adr
      baseline: uniform
      distributions: [antvel-v0-5]
    - claim: "Humanoid: mirrored training ranges give different returns on mirrored headings (0-180 on theta vs 180-360 on 360 - theta)"
      kind: mirrored_differ
      distributions: [humanoid-deg0-180, humanoid-deg180-360]
    - claim: "Humanoid: Meta-ADR's worst heading is better than uniform's (it generalizes across the range)"
      kind: worst_task_better
      sampler: meta-adr
      baseline: uniform
      distributions: [humanoid-deg0-360, humanoid-deg0-180, humanoid-deg180-360]
    - claim: "Humanoid: negative adaptation correlates positively with performance for both samplers, and Meta-ADR does not change it"
      kind: correlation
      distributions: [humanoid-deg0-360, humanoid-deg0-180, humanoid-deg180-360]
    - claim: "Ant-Navigation: the samplers do not differ"
      kind: no_difference
      sampler: meta-adr
      baseline: uniform
      margin: 10.0
      distributions: [antnav-pm3]
  figures:
    - {kind: return_by_task, name: antvel_return_by_speed, distributions: [antvel-v0-3, antvel-v0-5],
       title: "Ant-Velocity: post-adaptation return by target speed"}
    - {kind: learning_curves, name: antvel_convergence, distributions: [antvel-v0-3, antvel-v0-5]}
    - {kind: goal_heatmaps, name: antnav_heatmaps, distributions: [antnav-pm3]}
    - {kind: negative_adaptation, name: humanoid_negative_adaptation,
       distributions: [humanoid-deg0-360, humanoid-deg0-180, humanoid-deg180-360]}
    - {kind: humanoid_table, name: humanoid_tables, distributions: [humanoid-deg0-360, humanoid-deg0-180, humanoid-deg180-360]}
