"""Where the robustness scenarios and the run's pieces were before: kept importable.

The named scenarios are :mod:`exo_ilc.config.robustness`; the law and the trial-to-trial
variations of a run are :mod:`exo_ilc.sim.setup`'s (the one run assembly).
"""

from exo_ilc.config.robustness import (
    SCENARIOS,
    RobustnessScenario,
    case_scenario,
    robustness_scenarios,
)
from exo_ilc.control.registry import SELF_LIMITING_LAWS
from exo_ilc.sim.setup import learning_options
from exo_ilc.sim.setup import scenario_law as build_law

__all__ = [
    "RobustnessScenario",
    "robustness_scenarios",
    "SCENARIOS",
    "case_scenario",
    "build_law",
    "learning_options",
    "SELF_LIMITING_LAWS",
]
