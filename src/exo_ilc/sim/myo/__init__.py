"""The MyoArm's parts: the coordinate mapping (no MuJoCo needed) and the model's loading.

The plant itself is :class:`exo_ilc.sim.musculoskeletal.MusculoskeletalPlant`.
"""

from exo_ilc.config.muscles import MUSCLE_GROUPS
from exo_ilc.sim.myo.mapping import ShoulderMapping
from exo_ilc.sim.myo.model import MyoOptions, Spasticity

__all__ = ["ShoulderMapping", "MyoOptions", "Spasticity", "MUSCLE_GROUPS"]
