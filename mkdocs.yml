site_name: sephyr
site_description: Collision avoidance in optimal control with decoupled separating hyperplanes
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions: [admonition, tables, toc, pymdownx.superfences]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Configuration reference: configuration.md
  - The method: method.md
  - Plugins and hooks: plugins.md
  - Robots and arms: robots.md
  - Studies: studies.md
  - Scaling studies: scaling.md
  - In clutter: clutter.md
  - Between samples: between_samples.md
  - Solvers: solvers.md
  - Moving obstacles and re-planning: moving.md
  - Reproduction of the paper: reproduction.md
  - Reliability: reliability.md
  - Python API and CLI: api.md
  - Benchmarks: benchmarks.md
