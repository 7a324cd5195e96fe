# The documentation site: `mkdocs build --strict` (CI runs it; a warning fails the build).
# To add a page: put it in docs/ and add one line to `nav` below (see docs/index.md).
site_name: squeal
site_description: Pin-on-disc brake-squeal model (Magnier, Brunel & Dufrénoy 2014) - library, CLI, FMU and service
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false          # no web fonts fetched from outside; the site works offline
  features:
    - navigation.sections
    - content.code.copy

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]

nav:
  - Home: index.md
  - Model: model.md
  - Python & CLI guide: guide.md
  - Reproducing the paper: reproduce.md
  - Calibration: calibration.md
  - Model notes: model-notes.md
  - Damping & sensitivity: damping-and-sensitivity.md
  - Correlated fields & pad geometry: fields-and-geometry.md
  - Nonlinear transient: transient.md
  - Probability of squeal over tolerances: uq.md
  - FMU: fmu.md
  - Native FMU: fmu-native.md
  - Service: service.md
  - Deploy: deploy.md
  - Performance: performance.md
  - API reference: api.md
