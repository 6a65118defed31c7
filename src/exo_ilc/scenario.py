"""Where :mod:`exo_ilc.config.scenario` was before the config package: kept importable."""

from exo_ilc.config.scenario import (
    MAX_SAMPLES,
    N_JOINTS,
    PAPER_SCENARIO,
    SCHEMA,
    Scenario,
    load_run_scenario,
    load_scenario,
)

__all__ = [
    "load_scenario",
    "load_run_scenario",
    "Scenario",
    "PAPER_SCENARIO",
    "N_JOINTS",
    "MAX_SAMPLES",
    "SCHEMA",
]
