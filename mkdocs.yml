# The documentation site: `make docs` builds it strictly (every warning is an error) into build/docs.
site_name: weatherfit
site_description: Robust building control from real typical-year weather
docs_dir: docs
site_dir: build/docs
strict: true
# the griffe extension of the API reference is code, not a page
exclude_docs: |
  extensions/
theme:
  name: mkdocs
nav:
  - Quickstart: index.md
  - Reproduction report: reproduction.md
  - How-to guides:
      - Your own agent: own-agent.md
      - Your own building: howto-building.md
      - A new curriculum: howto-curriculum.md
      - A Ray cluster (evaluation and sweep): howto-ray.md
      - Analyse results with pandas: howto-analysis.md
  - Using the suite:
      - The dataset: dataset.md
      - Training: training.md
      - Training speed: training-speed.md
      - Evaluation: evaluation.md
      - Reports: reports.md
      - Benchmarks: benchmarks.md
  - Background:
      - The environment: environment.md
      - Architecture: architecture.md
      - Extending the suite: extending.md
      - Guarantees: guarantees.md
      - Scraping the weather sites: scraping.md
      - Reference results: reference-results.md
  - API reference:
      - Entry points: api.md
      - Weather data: api-weatherfit.md
      - Training: api-training.md
      - Evaluation and reports: api-evaluation-reports.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - docs/extensions/numpy_fields.py:NumpyProseFields
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
