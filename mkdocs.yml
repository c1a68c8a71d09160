# The documentation site. Build: .venv/bin/mkdocs build --strict (CI runs it; tests/test_docs.py too).
site_name: msdpn
site_description: Dense depth from a monocular camera and a 2D LiDAR (MSDPN, IROS 2020, and its baselines)
docs_dir: docs
site_dir: site
strict: true

# Every page must be in the nav, every link and anchor must resolve: strict turns these into errors.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default
    primary: indigo

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths:
            - packages/msdpn-core/src
            - packages/msdpn-data/src
            - packages/msdpn-models/src
            - packages/msdpn-bench/src
            - packages/msdpn-ros/src
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Rig geometry and conventions: concepts/rig.md
      - Geometry and calibration files: concepts/geometry.md
      - proj-d and ref-d: concepts/input-methods.md
      - The ref-d definition: concepts/reference-depth.md
      - Scan dropout: concepts/dropout.md
      - Metrics and aggregation: concepts/metrics.md
      - The store: store.md
      - Training views: concepts/views.md
  - Datasets:
      - Synthetic: datasets/synthetic.md
      - KITTI: datasets/kitti.md
      - KITTI depth completion: datasets/kitti-dc.md
      - NCLT: datasets/nclt.md
      - KAIST RGBD-scan: datasets/kaist.md
      - ROS bags: datasets/rosbag.md
  - Your own robot:
      - From calibration to ONNX: your-robot.md
      - The rig file: rig-file.md
      - Predict and export: predict-export.md
      - The ROS node: ros-node.md
  - Models:
      - models/index.md
      - MSDPN: models/msdpn.md
      - Ma and Karaman: models/ma-karaman.md
      - Liao et al.: models/liao.md
      - Cheng et al. (CSPN): models/cheng-cspn.md
      - Building blocks and losses: models/building-blocks.md
      - Params and FLOPs: models/profile.md
  - Reproducing the paper:
      - reproducing.md
      - The recipe study: results/recipe-study/README.md
      - "The recipe study: runs and verdicts": results/recipe-study/study.md
  - Writing a model plugin: plugins.md
  - Architecture of this repository: architecture.md
  - API reference:
      - reference/index.md
      - msdpn_core: reference/core.md
      - msdpn_data: reference/data.md
      - msdpn_models: reference/models.md
      - msdpn_bench: reference/bench.md
      - msdpn_ros: reference/ros.md
