"""Studies: thin loops over the one run assembly (:func:`exo_ilc.sim.setup.setup_run`).

* :mod:`exo_ilc.studies.paper` -- the paper's scenario on each of its plants, every output in
  one folder (``exo-ilc paper``);
* :mod:`exo_ilc.studies.cases` -- a case: one law on one robustness scenario;
* :mod:`exo_ilc.studies.compare` -- every law on every scenario (``exo-ilc compare``);
* :mod:`exo_ilc.studies.study` -- the paper law's ambiguities, option by option
  (``exo-ilc study``);
* :mod:`exo_ilc.studies.cohort` -- laws on a population of virtual patients
  (``exo-ilc cohort``).
"""
