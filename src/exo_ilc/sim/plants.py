"""The plants under their former module name: a re-export.

The plants live in :mod:`exo_ilc.sim.plant` (the :class:`Plant` interface,
:class:`TrialResult`, :class:`StateBound`), :mod:`exo_ilc.sim.linearized`
(:class:`LinearizedPlant`, eq. 18) and :mod:`exo_ilc.sim.nonlinear` (:class:`NonlinearPlant`,
:class:`BatchResult`); the engines of the nonlinear plant in :mod:`exo_ilc.sim.engines`. This
module keeps ``from exo_ilc.sim.plants import ...`` working.
"""

from exo_ilc.sim.linearized import LinearizedPlant
from exo_ilc.sim.nonlinear import ENGINES, BatchResult, NonlinearPlant
from exo_ilc.sim.plant import Plant, StateBound, TrialResult

__all__ = [
    "TrialResult",
    "BatchResult",
    "Plant",
    "LinearizedPlant",
    "NonlinearPlant",
    "StateBound",
    "ENGINES",
]
