# The documentation site: `make docs` builds it into site/ with every warning an error.
site_name: pin-fdi
site_description: Model-based fault detection and isolation for URDF robot arms, on Pinocchio
docs_dir: docs
strict: true
# Pages not in the nav below are built and reported at info level only, so that a new
# page can land before its nav entry.
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started:
      - Install: install.md
      - Quickstart: quickstart.md
      - Examples: examples.md
  # one page per topic: a new guide goes under Guides
  - Guides:
      - The seed experiment and the controller: seed.md
      - A scenario for any arm: any-arm.md
      - "Every listed arm: the per-robot table": robots.md
      - Sensing, drives and friction of the simulated arm: sensing.md
      - Faults and diagnosis: diagnosis.md
      - "Isolation: groups, margin, low confidence": isolation.md
      - "One explicit fit: model, Kalman intensity, calibration": fit.md
      - "Threshold spread between training draws": calibration-spread.md
      - "Identification: excitation and held-out check": identification.md
      - Residuals robust to motion-dependent model error: robustness.md
      - "Re-basing: payload put down, a second fault, blind time": rebase.md
      - Guard rails against saturation and chatter: guard-rails.md
      - "Scoring: seeds, deadline, MDF, blind time": scoring.md
      - "The diagnosis in operation: unseen motions": operation.md
      - "Operation on the UR5: the elbow and wrist 3": operation-ur5.md
      - "Alarms after velocity reversals": operation-reversals.md
      - "What limits detection within 200 ms": detection-limits.md
      - Campaigns and datasets: campaigns.md
      - ROS 2 and Foxglove: ros2.md
      - "The diagnosis of a live arm: fdi.Monitor": monitor.md
      - "The compiled diagnosis step: numba kernels": compiled.md
      - Output files and their failures: outputs.md
      - "Events, alarms and frames": events.md
  - Reference:
      - Command line: cli.md
      - Scenario and campaign files: scenarios.md
      - "Specs in Python: building, replacing, checks": specs.md
      - Library: library.md
      - "Plugins: detectors, observers, fault kinds": plugins.md
      - API: api.md
  - Results: results.md
  - Speed: speed.md
  - "Start-up, campaign plan, warm run": startup.md

theme:
  name: mkdocs

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
