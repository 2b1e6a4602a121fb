# The docs site: `make docs` builds it into site/ with `mkdocs build --strict` (warnings fail).
site_name: spalp
site_description: Curriculum teachers for reinforcement learning (Random, ALP-GMM, SPALP, RIAC, Covar-GMM, SPDL)
docs_dir: docs
site_dir: site
strict: true
# The home page is README.md and the changelog page CHANGELOG.md, their links rewritten for the
# site (scripts/mkdocs_hooks.py).
hooks:
  - scripts/mkdocs_hooks.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false  # the system fonts: no request to a font service when a page is read
  features:
    - navigation.sections
    - toc.integrate  # the table of contents in the left column: room for the wide result tables
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - scripts/griffe_docstrings.py:SpalpDocstrings
            docstring_style: numpy
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            heading_level: 1

nav:
  - Home: index.md
  - Guide:
      - Teachers: teachers.md
      - Baselines: baselines.md
      - Toy hypercube: toy.md
      - Stump Tracks: stump_tracks.md
      - Ball catching: ball_catching.md
      - Training with SB3 and JAX: training.md
      - Experiments: experiments.md
      - Sweeps: sweeps.md
      - Integrations: integrations.md
      - Architecture: architecture.md
      - Promises: promises.md
      - Releasing: releasing.md
      - Changelog: changelog.md
  - Teachers one by one:
      - Random: teachers/random.md
      - ALP-GMM: teachers/alp_gmm.md
      - SPALP: teachers/spalp.md
      - RIAC: teachers/riac.md
      - Covar-GMM: teachers/covar_gmm.md
      - SPDL: teachers/spdl.md
      - ADR: teachers/adr.md
      - CURROT: teachers/currot.md
      - Setter-Solver: teachers/setter_solver.md
      - GoalGAN: teachers/goal_gan.md
  - Results:
      - Overview: results/README.md
      - Table 1: results/table1.md
      - Toy baselines: results/toy_baselines.md
      - Harder toy: results/harder_toy.md
      - Beyond the paper: results/beyond.md
      - Point mass: results/point_mass.md
      - Point mass plan: results/point_mass_plan.md
      - Toy zoo: results/toy_zoo.md
      - Toy zoo plan: results/toy_zoo_plan.md
  - API reference:
      - spalp.teachers: api/teachers.md
      - spalp.tasks: api/tasks.md
      - spalp.envs: api/envs.md
      - spalp.rl: api/rl.md
      - spalp.integrations: api/integrations.md
      - spalp.records: api/records.md
      - spalp.plots: api/plots.md
      - spalp.experiments: api/experiments.md
