# Bit-exact reruns (issue 19 item 8): the same Meta-ADR run twice, side by side, in distributions "a" and "b" that
# differ only in their label (Navigation2D +-2.0, the package-default Meta-ADR, where two of the 40 reproduction
# runs drifted apart), 100 iterations, three seeds. benchmarks/bitexact.py compares a/seedN with b/seedN.
name: bitexact-navigation
description: The same run twice side by side (a and b), three seeds, 100 iterations, to check bit-exact reruns.
base:
  env: sb3_meta/Navigation2D-v0
  maml_kwargs: {meta_batch_size: 20, fast_batch_size: 20, fast_lr: 0.1, n_inner_steps: 1, target_kl: 0.01}
  iterations: 100
  checkpoint_freq: 10
distributions:
  - {label: a, env_kwargs: {task_low: -2.0, task_high: 2.0}}
  - {label: b, env_kwargs: {task_low: -2.0, task_high: 2.0}}
samplers:
  - meta-adr
seeds: [0, 1, 2]
resources: {cpus_per_run: 1}
