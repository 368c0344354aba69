site_name: nsmc
site_description: Neuro sliding mode control of robot manipulators (Ertugrul & Kaynak, Mechatronics 2000)
docs_dir: docs
site_dir: site
strict: true
hooks:
  - mkdocs_hooks.py
theme:
  name: material
  font: false   # system fonts: the site loads nothing from the network
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - mkdocs_hooks.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
nav:
  - Home: index.md
  - Tutorials:
      - Reproduce the paper: tutorials/reproduce_the_paper.md
      - NSMC on your own URDF arm: tutorials/your_urdf_arm.md
      - Compare controllers: tutorials/compare_controllers.md
      - To C and to a robot: tutorials/to_c_and_a_robot.md
      - A reinforcement-learning loop: tutorials/reinforcement_learning.md
  - Guide:
      - Install: guide/install.md
      - Your own plant: guide/own_plant.md
      - Your own controller: guide/own_controller.md
      - The Gymnasium environment: guide/gym_env.md
      - Configuration: configuration.md
      - Preset values on the paper arm: guide/presets.md
      - Standard arms: arms.md
      - Baselines:
          - baselines.md
          - Adaptive SMC: baselines/adaptive_smc.md
          - Feedback-error learning: baselines/fel.md
          - RBF-network SMC: baselines/rbf_smc.md
          - Slotine-Li: baselines/slotine_li.md
          - Super-twisting: baselines/super_twisting.md
          - Terminal SMC: baselines/terminal_smc.md
      - Deployment: deployment.md
      - Identification: identification.md
  - Studies:
      - Reproduction: reproduction.md
      - Equations: equations.md
      - Any manipulator: any_manipulator.md
      - Suite: suite.md
      - Performance: performance.md
  - Reference:
      - Glossary: glossary.md
      - Architecture: architecture.md
      - API:
          - api/index.md
          - Plants: api/plants.md
          - Controllers: api/controllers.md
          - Trajectories: api/trajectories.md
          - Simulation: api/sim.md
          - Metrics: api/metrics.md
          - Figures: api/figures.md
          - Experiments: api/experiments.md
          - Deployment: api/deploy.md
          - Environments: api/envs.md
