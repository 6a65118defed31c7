"""Learning within the actuators' limits: the names this module held, from their new homes.

The module was split along its seams; import from the homes in new code:

* :mod:`exo_ilc.control.torque_limits` -- :class:`TorqueMap`, the projections onto the
  limits, conditional integration in torque coordinates, the saturation mask and the
  effective command;
* :mod:`exo_ilc.control.qp` -- :class:`LiftedQP`, the sparse QP of one constrained update;
* :mod:`exo_ilc.control.constrained` -- :class:`ConstrainedNormOptimal`;
* :mod:`exo_ilc.control.wrappers` -- :class:`AntiWindup`, :class:`Forgetting` and
  :class:`TorqueGuard`.
"""

from __future__ import annotations

from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.qp import LiftedQP
from exo_ilc.control.torque_limits import (
    TorqueMap,
    effective_command,
    hold_saturated_torques,
    project_feedforward,
    project_to_torque_limits,
    saturation_mask,
    torque_excess,
)
from exo_ilc.control.wrappers import (
    ANTI_WINDUP_MODES,
    FORGETTING_MODES,
    AntiWindup,
    Forgetting,
    TorqueGuard,
)

__all__ = [
    "TorqueMap",
    "LiftedQP",
    "ConstrainedNormOptimal",
    "AntiWindup",
    "Forgetting",
    "TorqueGuard",
    "project_to_torque_limits",
    "project_feedforward",
    "torque_excess",
    "hold_saturated_torques",
    "saturation_mask",
    "effective_command",
    "ANTI_WINDUP_MODES",
    "FORGETTING_MODES",
]
