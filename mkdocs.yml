site_name: sb3-meta
site_description: Gradient-based meta-RL (MAML-TRPO) with learned task curricula (Meta-ADR) for Stable-Baselines3
docs_dir: docs
# A dead link, a missing page or a docstring mkdocstrings cannot render is an error: CI runs `mkdocs build --strict`.
strict: true
theme:
  name: readthedocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Training and evaluation: usage.md
  - Task environments: environments.md
  - Parallel sampling: parallel-sampling.md
  - Curricula and samplers: curricula.md
  - Why the ADR-default particles learn slowly: curriculum_diagnosis.md
  - Callbacks, logging and checkpoints: callbacks.md
  - Reptile: reptile.md
  - Experiments and the reproduction: experiments.md
  - Performance: performance.md
  - Development: development.md
  - API reference: api.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 3
