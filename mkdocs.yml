site_name: smpc-gym
site_description: Gymnasium testbed for stochastic MPC trajectory planning in crosswind and traffic
docs_dir: docs
site_dir: site
exclude_docs: |
  /griffe_sphinx_roles.py
theme:
  name: readthedocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Model and planner: model.md
  - Environment contract: contract.md
  - Scenarios: scenarios.md
  - Benchmark: benchmark.md
  - RL baselines: training.md
  - RL comparison: rl/README.md
  - RL plateau test: rl/plateau.md
  - RL layout-v0 runs: rl/layout_v0.md
  - Studies: studies.md
  - Risk scenes: risk.md
  - Fallback below p: fallback.md
  - Traffic scenes: traffic.md
  - Extending: extending.md
  - Performance: performance.md
  - Reliability: reliability.md
  - API reference:
      - smpc_gym: api/smpc_gym.md
      - smpc_gym.agents: api/agents.md
      - smpc_gym.planning: api/planning.md
      - smpc_gym.envs: api/envs.md
      - smpc_gym.benchmark: api/benchmark.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - fenced_code
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            extensions:
              # the docstrings' Sphinx roles (:func:`x`, :class:`~a.B`, ...) as cross-references
              - docs/griffe_sphinx_roles.py
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
