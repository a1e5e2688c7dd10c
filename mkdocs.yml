site_name: cosserat-jax
site_description: Differentiable simulation of nonlinear elastic rods as connected Cosserat points (Rubin 2001), in JAX.
repo_name: cosserat-jax
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocs-jupyter:
      # the notebooks are rendered with the outputs they are stored with (never re-run here:
      # `python notebooks/execute.py` runs them at full size and records their code hash)
      execute: false
      include_source: true
      include: ["tutorials/*.ipynb"]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            show_signature_annotations: false
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Getting started: index.md
  - Concepts: concepts.md
  - Tutorials:
      - A first rod in five minutes: tutorials/first_rod.ipynb
      - The element and homogeneous states: tutorials/element_and_homogeneous.ipynb
      - Ring and torsion: tutorials/ring_and_torsion.ipynb
      - The cantilever, convergence, buckling: tutorials/cantilever_convergence_buckling.ipynb
      - Branches and their stability: tutorials/branches_and_stability.ipynb
      - Hour-glass control: tutorials/hourglass_control.ipynb
      - Fitting constants to noisy data: tutorials/fitting.ipynb
      - Batched sweeps: tutorials/batched_sweeps.ipynb
      - Dynamics and implicit integrators: tutorials/dynamics.ipynb
      - 3-D and curved rods, export: tutorials/spatial_and_export.ipynb
      - Problem files and the CLI: tutorials/problem_files_and_cli.ipynb
  - How-to guides:
      - Statics: guides/statics.md
      - Continuation and branches: guides/continuation.md
      - Stability and vibration: guides/stability.md
      - Dynamics and choosing an integrator: guides/dynamics.md
      - Gradients and fitting: guides/gradients.md
      - Sweeps on many devices and hosts: guides/sweeps.md
      - Contact, several rods and joints: guides/contact.md
      - Problem files: guides/problem_files.md
      - 3-D rods and export to ParaView: guides/export.md
      - cosseratbench: guides/cosseratbench.md
  - CLI reference: cli.md
  - Paper reproduction: gallery.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Notes:
      - Hour-glass modes: hourglass.md
      - Ring and torsion: ring_torsion.md
      - The paper's text: paper_notes.md
  - API reference:
      - The model: api/model.md
      - Boundary, potential, mass, damping, post-processing: api/boundary.md
      - Solvers: api/solvers.md
      - Statics, dynamics, vibration, elastica: api/statics_dynamics.md
      - Continuation, batches, stability, fitting: api/continuation.md
      - The paper's problems: api/paper.md
      - Problem files and export: api/io.md
      - Figures and plotting: api/figures.md
exclude_docs: |
  tutorials/execute.py
