# The curriculum lab's comparison in MAML: on navigation-uniform's protocol (Navigation2D, reference MAML-TRPO
# settings, 200 meta-iterations, the final policy adapted with one inner step on the 9 x 9 goal grid [-2, 2]^2),
# two training boxes, five seeds, and five teachers: uniform goals, Meta-ADR (package default), and the three rival
# teachers with their papers' defaults. BoundaryADR's thresholds are post-adaptation returns fixed before any run:
# grow a boundary when its goals average at least -40 after adaptation (a trained policy's in-distribution return on
# the +-0.5 box is about -32, navigation-uniform's report), shrink it at -80 or below (about standing still at a
# goal 0.8 away). The run folders of navigation-uniform and navigation-meta-adr were not kept, so uniform and
# Meta-ADR run again here, with the same settings.
name: navigation-teachers
description: >-
  Teachers compared in MAML: uniform, Meta-ADR, ALP-GMM, BoundaryADR and PrioritizedTasks on Navigation2D +-0.5 and
  +-2.0, 5 seeds, 200 iterations, evaluated after one step on the 9 x 9 goal grid [-2, 2]^2.
base:
  env: sb3_meta/Navigation2D-v0
  maml_kwargs: {meta_batch_size: 20, fast_batch_size: 20, fast_lr: 0.1, n_inner_steps: 1, target_kl: 0.01}
  iterations: 200
  checkpoint_freq: 10
  evaluation: {low: -2.0, high: 2.0, step: 0.5, n_episodes: 20, n_steps: 1, seed: 0}
distributions:
  - {label: pm0.5, env_kwargs: {task_low: -0.5, task_high: 0.5}}
  - {label: pm2.0, env_kwargs: {task_low: -2.0, task_high: 2.0}}
samplers:
  - alp-gmm
  - {label: boundary-adr, sampler: boundary-adr, sampler_kwargs: {threshold_low: -80.0, threshold_high: -40.0}}
  - prioritized
  - uniform
  - meta-adr
seeds: [0, 1, 2, 3, 4]
resources: {cpus_per_run: 1}
report:
  converged_threshold: {pm0.5: -19.13, pm2.0: -76.52}
  converged_window: 10
  claims:
    - {claim: "ALP-GMM generalizes better than uniform in distribution", kind: better, sampler: alp-gmm, baseline: uniform, metric: in_post_mean}
    - {claim: "ALP-GMM generalizes better than uniform out of distribution", kind: better, sampler: alp-gmm, baseline: uniform, metric: out_post_mean}
    - {claim: "BoundaryADR generalizes better than uniform in distribution", kind: better, sampler: boundary-adr, baseline: uniform, metric: in_post_mean}
    - {claim: "BoundaryADR generalizes better than uniform out of distribution", kind: better, sampler: boundary-adr, baseline: uniform, metric: out_post_mean}
    - {claim: "PrioritizedTasks generalizes better than uniform in distribution", kind: better, sampler: prioritized, baseline: uniform, metric: in_post_mean}
    - {claim: "PrioritizedTasks generalizes better than uniform out of distribution", kind: better, sampler: prioritized, baseline: uniform, metric: out_post_mean}
    - {claim: "Meta-ADR generalizes better than uniform in distribution", kind: better, sampler: meta-adr, baseline: uniform, metric: in_post_mean}
    - {claim: "Meta-ADR generalizes better than uniform out of distribution", kind: better, sampler: meta-adr, baseline: uniform, metric: out_post_mean}
