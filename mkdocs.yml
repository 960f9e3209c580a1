site_name: crnsim
site_description: Node selection in communication-limited cognitive radar networks
repo_url: https://github.com/crnsim/crnsim
docs_dir: docs
strict: true
# A link to a missing page or anchor is a warning, so --strict fails on it.
validation:
  links:
    anchors: warn
    unrecognized_links: warn
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Getting started: index.md
  - The model: model.md
  - Components: components.md
  - Policies: policies.md
  - Your own policy: custom-policies.md
  - Policy API and registry: policies-api.md
  - Sweeps: sweeps.md
  - Reproducing the paper: reproduce.md
  - Running on Dask and Slurm: scaling.md
  - Reinforcement learning: learning.md
  - Reliability: reliability.md
  - Performance: performance.md
  - API reference:
      - The scenario and one run: api.md
      - Components: api-components.md
      - Policies: api-policies.md
      - Experiments: api-experiments.md
      - Figures and tables: api-figures.md
      - Gymnasium environment: api-envs.md
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            # Sphinx roles (:func:`x`) become cross-references, which --strict checks.
            extensions: ["tools/sphinx_roles.py:SphinxRoles"]
