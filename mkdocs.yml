# The documentation site: `make docs` builds it into site/ (`mkdocs build --strict`);
# `.venv/bin/mkdocs serve` previews it. Pages live in docs/; docs/hooks.py generates the model
# cards (from pretrained/*.json), the CLI reference (from lidar_nav_envs.cli.build_parser) and
# the included results files, and copies the figures of results/ into the site.
site_name: lidar-nav-envs
site_description: Gymnasium environments for 2D-lidar robot navigation with occupancy-image and VAE-latent observations
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py
  __pycache__/

hooks:
  - docs/hooks.py

extra_css:
  - stylesheets/extra.css

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/weather-night
        name: dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/weather-sunny
        name: light mode

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-api]  # made by docs/hooks.py: the package with wrappers/ and pretrained/ in it
          options:
            extensions:
              - docs/griffe_docstrings.py:SphinxRolesToCode
            docstring_style: google
            # The docstrings are written for help() and Sphinx-style readers as much as for
            # this site: an Args section griffe cannot split renders as written, not as an error.
            docstring_options:
              warnings: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            heading_level: 3
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            filters: ["!^_"]

validation:
  links:
    absolute_links: relative_to_docs  # /results/x.png: the repository's path, in the site too
    unrecognized_links: warn
    anchors: warn

nav:
  - Home: index.md
  - Installing: install.md
  - User guide:
      - Environments: environments.md
      - Observations and wrappers: observations.md
      - Vector envs: vector-env.md
      - Encoders: encoders.md
      - Bundled models: models.md
      - Training agents: training.md
      - Trained agents: agents.md
      - RL libraries: rl-libraries.md
      - Benchmarking an encoder: benchmarking.md
      - Your encoder in the experiment: bring-your-own-encoder.md
      - Real recordings: real-recordings.md
      - Past one machine (Ray): ray.md
  - Results:
      - About the results: results/index.md
      - The words of the results: vocabulary.md
      - The main job: results/main-job.md
      - Encoders and the pole: results/pole.md
      - The paper's experiment: results/experiment.md
      - Table I (encoder benchmark): results/table-1.md
      - The encoder board (what predicts the agent): results/board.md
  - Engineering:
      - Speed: speed.md
      - Reliability: reliability.md
      - Design: design.md
      - Writing these docs: writing-docs.md
  - Reference:
      - CLI: cli.md
      - API: api.md
      - Changelog: changelog.md
