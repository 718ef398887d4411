site_name: asyncnav
site_description: Asynchronous end-to-end learning for LiDAR quadrotor navigation, with a Rust core.
repo_url: https://github.com/asyncnav/asyncnav
edit_uri: ""
docs_dir: docs
# Build helpers (a griffe extension) live beside the pages; they are not pages. Each
# experiment's table.md is also in results/summary.md, the page that shows them.
exclude_docs: |
  _ext/
  results/*/table.md
  results/oracle/*/table.md

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - User guide:
      - Worlds: guide/worlds.md
      - LiDAR and the pillar image: guide/lidar.md
      - The environment: guide/environment.md
      - Policies and pilots: guide/policies.md
      - Evaluation: guide/evaluation.md
      - The paper's experiments: guide/experiments.md
      - Training recipes: guide/training.md
      - The safety shield: guide/safety.md
      - Deployment: guide/deployment.md
  - Reproducing the figures: reproducing.md
  - The paper's experiments, measured: results/summary.md
  - The oracle over the paper's conditions: results/oracle/summary.md
  - API reference:
      - asyncnav: api/asyncnav.md
      - asyncnav.spec: api/spec.md
      - asyncnav.envs: api/envs.md
      - asyncnav.vehicle: api/vehicle.md
      - asyncnav.models: api/models.md
      - asyncnav.pilots: api/pilots.md
      - asyncnav.evaluation: api/evaluation.md
      - asyncnav.experiments: api/experiments.md
      - asyncnav.workers: api/workers.md
      - asyncnav.learning: api/learning.md
      - asyncnav.safety: api/safety.md
      - asyncnav.deploy: api/deploy.md
      - asyncnav.ros2: api/ros2.md
      - asyncnav.geometry: api/geometry.md
      - asyncnav.checkpoint: api/checkpoint.md
      - asyncnav._core: api/core.md
  - Architecture: architecture.md
  - Benchmarks: benchmarks.md
  - Changelog: changelog.md

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            extensions:
              - griffe_sphinx
              - docs/_ext/sphinx_roles.py:SphinxRoles
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
