site_name: mjrisk
site_description: Risk-bounded motion planning in MuJoCo mazes
theme:
  name: material
nav:
  - Home: index.md
  - Environments: environments.md
  - Any map, any goal: any-map.md
  - Training: training.md
  - Certified planning: certified-planning.md
  - Moving obstacles: movers.md
  - The classical planner: classical.md
  - Evaluation, IRA, reproduction: evaluation.md
  - Speed: speed.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            docstring_style: sphinx
            scoped_crossrefs: true
            relative_crossrefs: true
