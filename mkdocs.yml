site_name: pda-neurocontrol
site_description: The PDA neurocontroller and SDS control in PyTorch
repo_url: ""
theme:
  name: material
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Architecture: architecture.md
  - Training the map: training.md
  - Self-organising layer: geometry.md
  - Fig. 4 reproduced: reproduce.md
  - Bioreactor and arm: plants.md
  - The papers' further claims: claims.md
  - Path planning: planning.md
  - Reaching among obstacles: reach.md
  - MuJoCo plants: mujoco.md
  - Reliability: reliability.md
  - Developing: develop.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            members_order: source
markdown_extensions:
  - admonition
  - pymdownx.superfences
  - tables
