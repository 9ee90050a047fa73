site_name: cvt_sim
site_description: Discrete-element simulator of a chain CVT (involute and pinned chains), ROS 2 plant, Rerun telemetry, Dask sweeps
repo_name: cvt_sim
strict: true
docs_dir: docs
site_dir: site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The model: model.md
      - Integrators and accuracy: integrators.md
      - "Shifting: friction, actuation, TCU": shifting.md
      - ROS 2: ros.md
      - FMU (FMI co-simulation): fmu.md
      - Telemetry and the main job: telemetry.md
      - Sweeps and maps: sweeps.md
      - Polygonal action and V8: polygonal.md
      - Validation: validation.md
      - Static models: static.md
  - Reference:
      - Python API: api.md
      - ROS parameters: reference/ros-parameters.md
      - ROS topics: reference/ros-topics.md
      - Configuration keys: reference/config-keys.md
      - Command line: reference/cli.md
  - Benchmarks: benchmarks.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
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
          paths: [cvt_sim, cvt_msgs_py]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
