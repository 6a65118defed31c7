# The docs site: `make docs` builds it into site/ (tools/docs_site.py assembles the sources in
# build/docs-src first: the README as the home page, docs/, the executed notebooks, the API
# pages). `--strict` makes a broken link or a docstring mkdocstrings cannot read an error.
site_name: exo-ilc
site_description: Dynamics and iterative learning control of upper-limb rehabilitation exoskeletons
docs_dir: build/docs-src
site_dir: site
use_directory_urls: false      # the site also works opened from disk (file://)
strict: true

theme:
  name: material
  font: false                  # no Google fonts: nothing is fetched when a page is read
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences

plugins:
  - search
  - mkdocs-jupyter:
      execute: false           # executed before, by make test or tools/docs_site.py
      include_source: true
      include_requirejs: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_submodules: false

validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Guide:
      - Usage: usage.md
      - The paper's experiment: paper-experiment.md
      - All option combinations: option_study.md
      - The arm and its models: model.md
      - Convergence analysis: analysis.md
      - Robustness: robustness.md
      - Learning the patient: learning-the-patient.md
      - Weak patients: weak-patients.md
      - Assist as needed: assist-as-needed.md
      - Real patients (MyoArm): real-patients.md
      - Sessions: session.md
      - Cohorts: cohorts.md
      - The compiled engine: compiled-engine.md
      - Playback: playback.md
      - Benchmarks: benchmarks.md
      - Changelog: changelog.md
  - Contributing:
      - The architecture: dev/architecture.md
  - Notebooks:
      - The arm: notebooks/01_the_arm.ipynb
      - The paper's experiment: notebooks/02_paper_experiment.ipynb
      - The ambiguities: notebooks/03_ambiguities.ipynb
      - Playback: notebooks/04_playback.ipynb
      - Your patient: notebooks/05_your_patient.ipynb
      - Learning the patient: notebooks/06_learning_the_patient.ipynb
      - A session: notebooks/07_session.ipynb
      - A cohort: notebooks/08_cohort.ipynb
      - Assist as needed: notebooks/09_assist_as_needed.ipynb
      - The 7-joint arm: notebooks/10_seven_joint_arm.ipynb
      - A musculoskeletal session: notebooks/11_musculoskeletal_session.ipynb
  - API reference:
      - exo_ilc: api/index.md
      - exo_ilc.sim: api/sim.md
      - exo_ilc.studies: api/studies.md
      - exo_ilc.control: api/control.md
      - exo_ilc.config: api/config.md
      - exo_ilc.dynamics: api/dynamics.md
      - exo_ilc.session: api/session.md
      - exo_ilc.parallel: api/parallel.md
      - exo_ilc.io: api/io.md
      - exo_ilc.report: api/report.md
      - exo_ilc.viz: api/viz.md
