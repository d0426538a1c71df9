site_name: adaptmpc
site_description: One-shot manipulation by iLQR model-predictive control under online-adapted local linear dynamics with learned priors
docs_dir: docs
site_dir: build/site
strict: true
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Installation: installation.md
  - The method: method.md
  - Tasks: tasks.md
  - Evaluation: evaluation.md
  - Priors and training: priors.md
  - Your own robot: robot.md
  - Performance: performance.md
  - Results: results.md
  - Development: development.md
  - API reference:
      - Overview: api/index.md
      - adaptmpc.core: api/core.md
      - adaptmpc.controllers: api/controllers.md
      - adaptmpc.priors: api/priors.md
      - adaptmpc.data: api/data.md
      - adaptmpc.envs: api/envs.md
      - adaptmpc.experiments: api/experiments.md
  - Lab notebook: notebook.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: google
            # "u_min, u_max: ..." documents two parameters in one entry.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
