site_name: bt-assembly
site_description: >-
  Peg-in-hole assembly on a simulated UR5e + Robotiq 2F-85 as py_trees behaviour trees in YAML,
  with a hybrid force-motion controller and residual SAC policies.
docs_dir: docs
site_dir: site
strict: true
# The docs folder also holds the README's figures; nothing else in it is a page.
exclude_docs: |
  *.py

theme:
  name: material
  font: false          # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.arithmatex:
      generic: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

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
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Command line: cli.md
  - User guide:
      - The cell: cell.md
      - "Parts: round pins, keys, NIST ATB1": parts.md
      - The controller: controller.md
      - Skills and tree YAML: skills.md
      - Scenario suites: suites.md
      - Residual learning: learning.md
      - "Scale-out: pool, Ray, sweeps": scale-out.md
      - Map of the envelope: envelope.md
      - Adapting the skill to a new condition: adapting.md
      - The browser monitor: monitor.md
      - "Robots: UR5e and Panda": robots.md
  - Reference:
      - YAML reference: reference.md
      - API reference: api.md
  - Results: results.md
  - Design notes: design.md
