site_name: rocsafe-dbn
site_description: Dynamic Bayesian Network toolkit for planning and running drone searches of hazardous scenes
strict: true
exclude_docs: |
  hooks.py
  diagrams.py
  sphinx_roles.py

# The site loads nothing from another host: no web fonts (the system's), no repo_url (the theme
# would ask the GitHub API for the repository's stars), mermaid drawn to SVG by docs/hooks.py.
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

hooks:
  - docs/hooks.py

extra:
  social:
    - icon: fontawesome/brands/github
      link: https://github.com/rocsafe-dbn/rocsafe-dbn
      name: the source on GitHub

plugins:
  - search
  - mkdocs-jupyter:
      execute: true
      include: ["notebooks/*.ipynb"]
      allow_errors: false
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            extensions:
              - docs/sphinx_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            warn_unknown_params: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The world model: concepts/world-model.md
      - Filters and why they agree: concepts/filters.md
      - Beyond exact filtering: inference.md
      - The stopping rule (SPRT): concepts/sprt.md
      - Move-selection strategies: concepts/strategies.md
      - Simulation and the engine: concepts/simulation.md
      - Several targets and agents: concepts/several.md
      - Sensors beyond binary: concepts/sensors.md
      - Survey and routing: survey.md
  - How-to guides:
      - Declare and search a variant: models.md
      - Run a study on a Dask cluster: howto/dask-study.md
      - Plan and export a survey: howto/plan-a-survey.md
      - Run the agent beside a real flight: howto/live-search.md
      - Start the search from the survey: howto/survey-prior.md
      - Fit a model to logs: howto/fit-a-model.md
      - How long will the search take with this fleet: howto/search-time.md
      - The mission designer app: app.md
      - Troubleshooting: troubleshooting.md
  - Reference:
      - Command line: reference/cli.md
      - Configuration keys: reference/configuration.md
      - File formats: reference/file-formats.md
      - API: reference/api.md
  - Notebooks:
      - The DBN core: notebooks/dbn_core.ipynb
      - A search experiment: notebooks/search_experiment.ipynb
      - Several targets: notebooks/several_targets.ipynb
      - The search in seconds: notebooks/search_in_seconds.ipynb
      - Declared variants: notebooks/declared_variants.ipynb
      - Survey planning: notebooks/survey_planning.ipynb
      - Particle filtering: notebooks/particle_filter.ipynb
  - Results:
      - Measurements and experiments: results.md
      - Performance: performance.md
  - Changelog: changelog.md
