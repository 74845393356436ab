# The documentation site: `mkdocs serve` (local preview), `mkdocs build --strict` (CI:
# warnings are errors). Needs the docs extra: pip install -e ".[docs]".
site_name: moprl
site_description: Multi-objective planning over reinforcement-learned subtasks for finite-trace LTL tasks
docs_dir: docs
site_dir: site
strict: true
repo_url: https://github.com/casoku/thesis
repo_name: the thesis's code
edit_uri: ""
copyright: moprl developers, MIT licence

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: { icon: material/brightness-7, name: Dark mode }
    - scheme: slate
      primary: indigo
      toggle: { icon: material/brightness-4, name: Light mode }

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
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
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            # inline Sphinx roles (:class:`Domain`) become links (docs/design.md)
            extensions:
              - docs/_ext/sphinx_roles.py:SphinxRoles

exclude_docs: |
  /_ext/

not_in_nav: |
  /examples/*

nav:
  - Home: index.md
  - Install: install.md
  - Quick start: quickstart.md
  - Tutorial: tutorial.md
  - Guide:
      - Worlds: worlds.md
      - Tasks: tasks.md
      - Subtasks: subtasks.md
      - Planning: planning.md
      - Learning: learning.md
      - Control and guarantees: control.md
      - The explorable report: report.md
      - Your own environment: domains.md
      - Large worlds and clusters: cluster.md
      - Reproducing the thesis: reproducing.md
  - Results:
      - Against the thesis: results.md
      - DiRL's 16 rooms: rooms.md
      - MuJoCo's PointMaze: pointmaze.md
      - What the thesis reports: thesis.md
  - Design: design.md
  - API reference:
      - Pipeline: api/pipeline.md
      - Worlds: api/world.md
      - Tasks: api/tasks.md
      - Subtasks: api/subtasks.md
      - Domains: api/domains.md
      - Planning: api/planning.md
      - Learning: api/learning.md
      - Control: api/control.md
      - Guarantees: api/guarantees.md
      - Methods: api/methods.md
      - Baselines: api/baselines.md
      - Experiments: api/experiments.md
      - Errors, extras, files and numerics: api/support.md
  - Changelog: changelog.md
