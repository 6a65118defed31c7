"""Scenarios as validated data.

* :mod:`exo_ilc.config.checks` -- the one validator of TOML keys and law parameters;
* :mod:`exo_ilc.config.scenario` -- :class:`~exo_ilc.config.scenario.Scenario`, the paper's
  defaults (the shipped ``paper.toml``, the one place they are written) and overrides;
* :mod:`exo_ilc.config.robustness` -- the named robustness scenarios of ``exo-ilc compare``.

This package's ``__init__`` imports nothing, so that the control layer can use the checks
without importing the scenario (which imports the control layer).
"""
