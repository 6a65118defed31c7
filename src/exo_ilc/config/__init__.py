"""Scenarios as validated data.

* :mod:`exo_ilc.config.scenario` -- :class:`~exo_ilc.config.scenario.Scenario`, the paper's
  defaults (the shipped ``paper.toml``, the one place they are written) and overrides;
* :mod:`exo_ilc.config.robustness` -- the named robustness scenarios of ``exo-ilc compare``.

The checks every key goes through are :mod:`exo_ilc.checks`, at the package's root beside
:mod:`exo_ilc.errors`: the control layer uses them too, without importing the scenario.
"""
