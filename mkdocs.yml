site_name: explorer — two-view geometry made visible
site_description: Every estimator of F of Zhang's review, Faugeras & Lustman's piecewise-planar engine, reconstructions, in JupyterLab
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
  locale: en
strict: true
nav:
  - Home: index.md
  - Conventions: conventions.md
  - The app: app.md
  - Reliability: reliability.md
  - Theory and use:
      - Estimators of F (Zhang 1996): estimators.md
      - Piecewise-planar engine (Faugeras & Lustman 1988): planar.md
      - Reconstruction: reconstruction.md
      - Exports: exports.md
      - 3D scenes (pyvista): view3d.md
      - Matching: matching.md
      - Sample pairs: data.md
  - Benchmarks:
      - Tables 1 and 2 of the review: benchmarks/zhang_tables.md
      - Speed beside OpenCV and kornia: benchmarks/speed.md
      - The corridor: benchmarks/corridor.md
      - Robust F and H beside the anchors: benchmarks/robust.md
      - Matching: benchmarks/matching.md
      - Planes: benchmarks/planes.md
      - Planes, time on a quiet machine: benchmarks/planes_time.md
      - Fig. 5 of Faugeras & Lustman: benchmarks/fig5_stability.md
      - Triangulation: benchmarks/reconstruction.md
      - The app's latencies: benchmarks/app.md
  - API:
      - explorer: api/explorer.md
      - explorer.geometry: api/geometry.md
      - explorer.planar and explorer.kalman: api/planar.md
      - explorer.reconstruction: api/reconstruction.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - tables
  - toc:
      permalink: true
