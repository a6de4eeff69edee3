site_name: pmill_rs
site_description: PMILL, the distinct-element model of grinding balls in a planetary ball mill (Dallimore & McCormick), on a Rust core with a Python package
docs_dir: docs
site_dir: site
strict: true
# Every broken link, unknown anchor or page outside the nav fails the strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
exclude_docs: |
  griffe_rest.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - sane_lists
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
          paths: [python]
          options:
            # The docstrings are reST-ish prose (``literals``, :func:`x` roles, doctests),
            # without Google or NumPy sections; docs/griffe_rest.py turns them into Markdown.
            docstring_style: sphinx
            extensions:
              - docs/griffe_rest.py:RestToMarkdown
            members_order: source
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            merge_init_into_class: true
            show_attribute_values: false

nav:
  - Home: index.md
  - Commands: commands.md
  - Using the Python API: guide.md
  - The model: model.md
  - Reproducing the paper: reproduction.md
  - Measurements: measurements.md
  - The effect catalog: effects.md
  - The diagnosis: diagnosis.md
  - Camera tracks: tracks.md
  - Performance: performance.md
  - Code layout: layout.md
  - Contributing: contributing.md
  - API reference:
      - Overview and pmill_rs: api/index.md
      - pmill_rs.effects: api/effects.md
      - pmill_rs.measurements: api/measurements.md
      - pmill_rs.comparison: api/comparison.md
      - pmill_rs.predictions, observables: api/predictions.md
      - pmill_rs.calibration: api/calibration.md
      - pmill_rs.params: api/params.md
      - pmill_rs.options: api/options.md
      - pmill_rs.diagnosis: api/diagnosis.md
      - pmill_rs.discrepancy: api/discrepancy.md
      - pmill_rs.study: api/study.md
      - pmill_rs.tracks: api/tracks.md
      - pmill_rs.trajectory: api/trajectory.md
      - pmill_rs.kinematic: api/kinematic.md
      - pmill_rs.millfile: api/millfile.md
      - pmill_rs.synthetic: api/synthetic.md
      - pmill_rs.plot: api/plot.md
      - pmill_rs.errors: api/errors.md
