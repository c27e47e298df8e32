site_name: fuzzyftc
site_description: Direct adaptive fuzzy fault-tolerant tracking control, simulated, studied and exported
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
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
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Getting started: index.md
  - Tutorials:
      - Reproduce the paper: tutorials/reproduce.md
      - Your own plant: tutorials/own-plant.md
      - Your own fault: tutorials/own-fault.md
      - Your own controller: tutorials/own-controller.md
      - A campaign: tutorials/campaign.md
      - The explorer: tutorials/explorer.md
      - Exporting C: tutorials/export-c.md
  - Notes:
      - Reproduction: reproduction.md
      - Controllers: controllers.md
      - Campaigns: campaigns.md
      - The explorer: explorer.md
      - The controller as C: export_c.md
      - Performance: performance.md
  - API reference:
      - fuzzyftc: api/index.md
      - Scenarios: api/scenarios.md
      - Simulation and results: api/simulation.md
      - Plants: api/plants.md
      - Controllers: api/controllers.md
      - Faults: api/faults.md
      - Metrics: api/metrics.md
      - Campaigns: api/campaigns.md
      - Export to C: api/export.md
