site_name: coop_qp
site_description: >-
  Cooperative manipulation: several torque-controlled arms carrying one object, from Khatib's
  augmented object to a whole-body QP, validated in MuJoCo.
repo_url: https://github.com/coop-qp/coop_qp
edit_uri: blob/main/docs/
docs_dir: docs
exclude_docs: |
  hooks/
theme:
  name: readthedocs
  navigation_depth: 3
hooks:
  - docs/hooks/reference.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Command line: cli.md
  - Task files: tasks.md
  - Robots: robots.md
  - The control law: control.md
  - Allocators: allocators.md
  - Adaptive control: adaptive.md
  - Whole-body QP: qp.md
  - Friction grasps: friction.md
  - The real robot's imperfections: perturbations.md
  - Stress tests and sweeps: stress.md
  - Campaigns: campaigns.md
  - Notebooks and logs: notebooks.md
  - Visualization: visualization.md
  - Performance and benchmarks: performance.md
  - Architecture: architecture.md
  - The papers and their errata: papers.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 3
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
