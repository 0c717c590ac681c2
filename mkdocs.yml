# The user's guide: `make docs` builds it into site/ (strict: a warning fails the build).
site_name: ropeclean-drake
site_description: Force-tracking adaptive impedance control with a disturbance observer for a facade-cleaning robot, on Drake
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
  navigation_depth: 3
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
hooks:
  - scripts/docs_hooks.py
plugins:
  - search
  - include-markdown
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            heading_level: 2
nav:
  - Getting started: index.md
  - Using it:
      - Scenarios and their schema: scenarios.md
      - Stations: stations.md
      - Controllers: controllers.md
      - Analysis: analysis.md
      - Data tools: data-tools.md
      - Monte-Carlo and tuning: montecarlo.md
      - Calibration: calibration.md
  - The thesis:
      - Reproducing the thesis: reproduction.md
      - Our model against the thesis: compare.md
  - The bench:
      - Hardware guide: hardware.md
      - bench.yaml, every field: bench-yaml.md
  - Reference:
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Development:
      - Design: design.md
      - Speed: speed.md
      - Tests: tests.md
      - Examples: examples.md
