# The docs site: `make docs` builds it into site/; the test run builds it with --strict (tests/e2e/test_docs.py).
site_name: pamcts
site_description: Policy-Augmented Monte Carlo Tree Search, an online agent that keeps acting well when its environment changes
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# The CLI and wire references and the results/ pages are generated at every build (docs/hooks/reference.py).
hooks:
  - docs/hooks/reference.py

# Strict builds fail on a link to a missing page or to a missing anchor.
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/hooks/griffe_roles.py:SphinxRoles
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            line_length: 100
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            heading_level: 2

# A page that is not in the nav still builds (strict mode only reports it at INFO level); add new pages
# to the section they belong to below.
nav:
  - Home: index.md
  - The agent:
      - The algorithm: algorithm.md
      - α-selection: alpha-selection.md
      - Models and worlds: models.md
      - LunarLander snapshots: lunarlander.md
      - Search: search.md
      - Defaults and presets: defaults.md
      - Stale policies: policies.md
      - Continuous actions: continuous.md
  - The daemon:
      - Nodes and wire contract: daemon.md
      - Reliability: reliability.md
      - Docker Compose: compose.md
      - A secured wire: security.md
      - Live dashboard: dashboard.md
      - Recording and replay: recording.md
      - Parameters that drift: drift.md
      - NS-Gym: nsgym.md
      # Pages of the daemon's tooling go here.
  - Results:
      - Headline results: results/README.md
      - Table 1 in full: results/table1.md
      - Runtime in full: results/runtime.md
      - Noisy model in full: results/noisy.md
      - Quality suite (generated problems): results/quality.md
      - Reproducing the paper: reproduction.md
      - Benchmarks: benchmarks.md
  - Extending:
      - Your own environment: extending.md
      # Pages on other environments (e.g. NS-Gym) go here.
  - Reference:
      - CLI guide: cli.md
      - CLI reference: reference/cli.md
      - Wire reference: reference/wire.md
      - Python API:
          - Public API: api/index.md
          - Environment registry: api/envs.md
          - PA-MCTS and the planner: api/pamcts.md
          - α-selection: api/alpha.md
          - The online agent: api/online.md
          - Search: api/search.md
          - Models: api/models.md
          - Wire messages: api/schemas.md
