# The docs site: `mkdocs build --strict` (in the test command, warnings are errors). The pages
# are the docs/ files the repository shows; the API reference is generated from docstrings.
site_name: soda_bench
site_description: SODA (Provost, Kuipers & Miikkulainen 2006) rebuilt as a MuJoCo benchmark
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
nav:
  - Home: index.md
  - The manual: manual.md
  - The environment: environment.md
  - The real-world challenge: robustness.md
  - Under MuJoCo's dynamics: physics.md
  - The SODA agent:
      - agent.md
      - Its report: agent/report.md
  - Experiments:
      - experiments.md
      - The quick preset's report: quick/report.md
  - The paper, reproduced:
      - paper.md
      - Its numbers: paper/numbers.md
      - Its report: paper/report.md
      - With the printed GNG constants: paper-literal/numbers.md
  - Published results: published.md
  - Baselines: baselines.md
  - Your own agent: plugins.md
  - The maze family:
      - mazes.md
      - The ladder: mazes/ladder.md
      - The generalisation track: mazes/generalize.md
  - Speed: speed.md
  - Reliability: reliability.md
  - Clusters: cluster.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
