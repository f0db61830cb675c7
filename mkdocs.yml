# The API reference, built from the docstrings (offline: no theme asset is fetched).
#   pip install -e ".[docs]" && mkdocs build --strict
site_name: sa_gym
site_description: MuJoCo-based Gymnasium environments and wrappers for shared-autonomy research
docs_dir: docs
site_dir: build/docs  # git-ignored
strict: true
use_directory_urls: false

theme:
  name: readthedocs
  highlightjs: false  # would load highlight.js from a CDN
  navigation_depth: 2

markdown_extensions:
  - tables
  - toc:
      permalink: false
  - admonition

hooks:
  - docs/hooks/api_pages.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/hooks/griffe_docstrings.py:DocstringConventions
            docstring_style: google
            docstring_options:
              # the signatures carry the types; docstrings name and explain the arguments
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Algorithms: algorithms.md
  - Scaling on Ray: scaling.md
  - Performance: performance.md
  - API reference:
      - Base: api/base.md
      - Environments: api/envs.md
      - Indoor teleoperation: api/envs/indoor.md
      - Excavator truck loading: api/envs/excavator.md
      - Operators: api/operators.md
      - Data: api/data.md
      - Learning: api/learning.md
      - Assist: api/assist.md
      - Wrappers: api/wrappers.md
      - Teleoperation: api/teleop.md
      - Bench: api/bench.md
      - Evaluation: api/evaluation.md
      - User studies: api/study.md
      - Training: api/training.md
      - Reproduce: api/reproduce.md
      - Command line: api/cli.md
