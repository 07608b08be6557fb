# The documentation site: `make docs` assembles its sources from README.md, docs/ and the
# committed result tables (pipeline/report/site.py) into build/site-src, then builds it
# strictly (a broken link, anchor or API reference fails) into build/site.
site_name: erosion-mpc
site_description: Stochastic MPC with a trajectory-level high-probability safety guarantee
docs_dir: build/site-src
site_dir: build/site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
  palette:
    - scheme: default
      primary: teal

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
      # GitHub's heading anchors, so that the links written for the repository host hold here
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # Sphinx roles in the docstrings become code spans (docs/site/griffe_roles.py)
            extensions:
              - docs/site/griffe_roles.py:SphinxRoles
            docstring_style: numpy
            filters: public
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - User guide:
      - Usage and configuration: usage.md
      - Your own system: own_system.md
      - The MPC and Monte Carlo: mpc.md
      - Bounds and certificates: bounds.md
      - Ordinary robots: robots.md
      - The paper's claims: claims.md
      - Benchmarks: benchmarks.md
      - Reproducing: reproduce.md
  - Results:
      - Claims (make reproduce): results/claims.md
      - Claims at paper scale: results/claims_full.md
      - Narrowest gap: results/min_width.md
      - Narrowest gap, look-ahead: results/min_width_lookahead.md
      - Certified Lipschitz bounds: results/certificates.md
      - Ordinary robots: results/robots.md
      - Step times: results/bench.md
      - Monte Carlo scaling: results/scaling.md
      - Backend agreement: results/agreement.md
  - API reference:
      - Tubes: api/tubes.md
      - Bounds: api/bounds.md
      - Systems: api/systems.md
      - Certificates: api/certify.md
      - Scenarios and terminal sets: api/scenarios.md
      - MPC protocols and settings: api/mpc.md
      - Monte Carlo: api/montecarlo.md
      - Result tables: api/tables.md
      - Errors: api/errors.md
