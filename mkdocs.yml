# The documentation site: `make docs` builds it into site/ (strict: a warning fails the build).
site_name: collab-marl
site_description: COLLAB-MARL (coalition labeling and structural entropy) on BenchMARL, tested and fast
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
# Pages take `collab <command> --help` texts, the studies' verdicts and their figures from their
# one home.
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
  griffe_doctests.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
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
            docstring_style: auto
            extensions: [docs/griffe_doctests.py]
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Set up and tests: install.md
  - Guide:
      - Training and the coalition group: training.md
      - Structural entropy: entropy.md
      - Evaluation and reports: reports.md
      - Sweeps and clusters: sweeps.md
      - Run folders from other people: trust.md
      - Videos: videos.md
      - Loggers: loggers.md
      - Environment families: families.md
      - COLLAB outside BenchMARL: outside-benchmarl.md
      - Python API: python.md
  - Commands:
      - collab train: commands/train.md
      - collab demo: commands/demo.md
      - collab entropy: commands/entropy.md
      - collab evaluate: commands/evaluate.md
      - collab report: commands/report.md
      - collab benchmark: commands/benchmark.md
      - collab render: commands/render.md
  - Results: results.md
  - Paper notes: paper-notes.md
  - The stack: stack.md
  - Layout: layout.md
  - Benchmarks: benchmarks.md
  - API reference:
      - collabmarl.entropy: reference/entropy.md
      - collabmarl.labeling: reference/labeling.md
      - collabmarl.experiment: reference/experiment.md
      - collabmarl.rollout: reference/rollout.md
      - collabmarl.analysis: reference/analysis.md
      - collabmarl.stats: reference/stats.md
      - collabmarl.report: reference/report.md
      - collabmarl.sweep: reference/sweep.md
      - collabmarl.render: reference/render.md
      - collabmarl.runs and errors: reference/runs.md
