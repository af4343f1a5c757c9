# The documentation site: the guides in docs/ and an API reference built from the
# docstrings (mkdocstrings). Builds offline: mkdocs build --strict --site-dir DIR
# (tests/test_docs.py does, in CI).
site_name: reload
site_description: ReLOaD's SimpleSim in JAX, with baselines, planners, training and evaluation
docs_dir: docs
strict: true
theme:
  name: mkdocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Quickstart and usage: quickstart.md
  - Guides:
      - Simulator semantics: semantics.md
      - Architecture: architecture.md
      - Training: training.md
      - Sweeps on Ray Tune: sweeps.md
      - Planner: planner.md
      - "Beyond the thesis: walls": world.md
      - Camera and learned detector: detector.md
      - First-person camera frames: frames.md
      - The detector loop: detector-loop.md
      - Solid and unknown targets, scenarios: scenarios.md
      - Map-image observations: map-observation.md
      - "Beyond the thesis: one table": beyond.md
      - Rendering, play, videos, figures: rendering.md
      - "ONNX export: acting without JAX": onnx.md
      - Reliability: reliability.md
      - "Speed: where a step's time goes": speed.md
      - Chapter 5 reproduced: report/report.md
      - Changelog: changelog.md
  - Results: results.md
  - Development: development.md
  - API reference:
      - reload.sim: api/sim.md
      - reload.envs: api/envs.md
      - reload.policies: api/policies.md
      - reload.evaluate: api/evaluate.md
      - reload.train: api/train.md
      - reload.render: api/render.md
      - reload.reproduce and the CLI: api/reproduce.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
hooks:
  - docs_hooks.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
            heading_level: 2
