site_name: timoshenko-cosim
site_description: Co-simulation of boundary adaptive fault-tolerant control of a flexible Timoshenko arm as FMI co-simulation FMUs
docs_dir: docs
# the built site, with the project's other build output (ignored by git)
site_dir: build/site
# every warning fails the build: a link to a missing page or anchor, a page not in the nav
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme: readthedocs
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
nav:
  - Home: index.md
  - The model: model.md
  - Results and figures: results-and-figures.md
  - Command line: command-line.md
  - Python API: python-api.md
  - Your own controller: your-own-controller.md
  - Sweeps: sweeps.md
  - Running other FMUs: other-fmus.md
  - Native blocks and FMI 3.0: native-and-fmi3.md
  - Other masters: other-masters.md
  - Numerics: numerics.md
  - Troubleshooting: troubleshooting.md
  - Extending: extending.md
  - Development: development.md
  - API reference: reference.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
