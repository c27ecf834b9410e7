site_name: tsmc-lab
site_description: Tune a finite-time continuous terminal sliding mode controller on robot arms, in the browser
docs_dir: docs
strict: true
theme:
  name: material
  font: false          # no Google Fonts: the site makes no request to another host
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search             # material's social and privacy plugins stay off: the build needs no network
markdown_extensions:
  - toc:
      permalink: true
  - attr_list
  - tables
  - admonition
nav:
  - Home: index.md
  - Install and test: install.md
  - Using the app: using.md
  - Teaching with it: teaching.md
  - Python API: api.md
  - Architecture: architecture.md
  - Science: science.md
  - Paper notes: paper-notes.md
  - Speed and load: speed.md
  - Serving a class: serving.md
  - Security and limits: security.md
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
