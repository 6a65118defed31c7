"""The compiled kernels under their former name: a re-export of :mod:`exo_ilc.dynamics.compiled`.

The kernels live in :mod:`exo_ilc.dynamics.compiled` (packing, generic, serial3r, trial,
threads); this module keeps ``from exo_ilc.dynamics import kernels`` and
``kernels.pack_model`` / ``kernels.terms_batch`` / ``kernels.trial`` ... working.
"""

from exo_ilc.dynamics.compiled import (
    NCOL,
    PARALLEL_MIN_STATES,
    PRISMATIC,
    REVOLUTE,
    forward_dynamics,
    inverse_dynamics,
    inverse_dynamics_batch,
    is_serial_3r,
    mass_matrix,
    pack3,
    pack_model,
    same_geometry,
    stack_models,
    terms,
    terms_batch,
    trial,
    trial_batch,
    trial_counted,
)

__all__ = [
    "NCOL",
    "REVOLUTE",
    "PRISMATIC",
    "PARALLEL_MIN_STATES",
    "pack_model",
    "stack_models",
    "same_geometry",
    "is_serial_3r",
    "pack3",
    "inverse_dynamics",
    "inverse_dynamics_batch",
    "forward_dynamics",
    "mass_matrix",
    "terms",
    "terms_batch",
    "trial",
    "trial_batch",
    "trial_counted",
]
