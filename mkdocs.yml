site_name: jaxtruck
site_description: A differentiable 8-DOF tractor-semitrailer simulator in JAX, for uncertainty in planning and control
repo_name: jaxtruck
docs_dir: docs
site_dir: site
strict: true
# hooks.py builds the API pages from the subpackages' public names, adds the notebooks and
# fills the generated tables from the committed JSON in docs/data; it is not a page
exclude_docs: |
  hooks.py
  README.md
hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.suggest
    - toc.follow
    - toc.integrate
  palette:
    - scheme: default
      primary: blue grey
      toggle:
        icon: material/brightness-4
        name: Dark mode
    - scheme: slate
      primary: blue grey
      toggle:
        icon: material/brightness-7
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      toc_depth: 3
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra:
  # the notebooks are executed at build time (docs/hooks.py, several at once), so the rendered
  # examples show their output and a notebook that fails fails the build;
  # JAXTRUCK_DOCS_EXECUTE=false renders them without running
  execute_notebooks: !ENV [JAXTRUCK_DOCS_EXECUTE, true]

extra_css:
  - stylesheets/extra.css

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      # docs/hooks.py executes the notebooks (extra.execute_notebooks), this renders them
      execute: false
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            show_if_no_docstring: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 3

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - Guide:
      - Reproducing the paper: guide/paper.md
      - Closed loop and scenarios: guide/closed-loop.md
      - Sensitivities: guide/sensitivities.md
      - Uncertainty: guide/uncertainty.md
      - Warning and speed adaptation: guide/safety.md
      - Robust planning: guide/planning.md
      - Learning environment: guide/learning.md
      - Parameter estimation: guide/estimation.md
      - The hybrid model: guide/hybrid.md
      - Scaling out: guide/scaling.md
      - Performance: guide/performance.md
      - Command line: guide/cli.md
  - File layouts: layouts.md
  - API reference:
      - api/index.md
      - jaxtruck: api/jaxtruck.md
      - jaxtruck.model: api/model.md
      - jaxtruck.sim: api/sim.md
      - jaxtruck.io: api/io.md
      - jaxtruck.uncertainty: api/uncertainty.md
      - jaxtruck.safety: api/safety.md
      - jaxtruck.estimation: api/estimation.md
      - jaxtruck.plotting: api/plotting.md
      - jaxtruck.paper: api/paper.md
      - jaxtruck.env: api/env.md
      - jaxtruck.cli: api/cli.md
  - Examples:
      - examples/01_quick_start.ipynb
      - examples/02_ensembles.ipynb
      - examples/03_sensitivities.ipynb
      - examples/04_parameter_estimation.ipynb
      - examples/05_warning_and_speed_adaptation.ipynb
      - examples/06_learning_pipeline.ipynb
      - examples/07_robust_planning.ipynb
      - examples/08_learning_environment.ipynb
  - Design notes: design-notes.md
  - Development: development.md
  - Changelog: changelog.md
