"""The registered plants: importing this module registers every plant the package has.

Each plant module registers its :class:`~exo_ilc.sim.plant.PlantSpec` where the plant is
defined (:mod:`exo_ilc.sim.linearized`, :mod:`exo_ilc.sim.nonlinear`,
:mod:`exo_ilc.sim.musculoskeletal`); a new plant is its module, one line here, and its
contract test passing.
"""

from __future__ import annotations

from types import MappingProxyType

import exo_ilc.sim.linearized
import exo_ilc.sim.musculoskeletal
import exo_ilc.sim.nonlinear  # noqa: F401 - each registers its plant
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.plant import REGISTERED, PlantSpec

__all__ = ["PLANTS", "PLAYBACK_ORDER", "plant_spec"]

#: Every plant by name (read-only; in the order the modules were first imported).
PLANTS = MappingProxyType(REGISTERED)
#: The plants in the order playback offers a run's (:attr:`PlantSpec.playback_rank`).
PLAYBACK_ORDER = tuple(sorted(PLANTS, key=lambda name: (PLANTS[name].playback_rank, name)))


def plant_spec(name: str) -> PlantSpec:
    """The registered plant ``name``, or one line naming the plants there are.

    Parameters
    ----------
    name : str

    Returns
    -------
    PlantSpec
    """
    try:
        return PLANTS[name]
    except KeyError:
        raise ExoIlcInputError(f"unknown plant {name!r} ({', '.join(sorted(PLANTS))})") from None
