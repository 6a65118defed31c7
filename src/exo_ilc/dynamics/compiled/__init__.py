"""Compiled (numba) rigid-body kernels and the compiled closed-loop trial.

The package, by seam:

* :mod:`~exo_ilc.dynamics.compiled.packing` -- a Pinocchio model as packed float arrays
  (:func:`pack_model`, :func:`stack_models`), the form every kernel takes;
* :mod:`~exo_ilc.dynamics.compiled.generic` -- kinematics, RNEA, A(q) and forward dynamics of
  any fixed-base chain of revolute and prismatic joints (:func:`inverse_dynamics`,
  :func:`forward_dynamics`, :func:`mass_matrix`, :func:`terms`, :func:`terms_batch`);
* :mod:`~exo_ilc.dynamics.compiled.serial3r` -- the register-resident fast path for serial
  chains of three revolute joints (:func:`pack3`);
* :mod:`~exo_ilc.dynamics.compiled.trial` -- one trial of the nonlinear closed loop (RK4 over
  the stage kernels) and batches of trials (:func:`trial`, :func:`trial_batch`);
* :mod:`~exo_ilc.dynamics.compiled.threads` -- the worker threads of batched calls.

Pinocchio stays the reference these kernels are checked against (``tests/test_engines.py``).
Compilation is lazy (at the first call of a kernel) and cached on disk (``cache=True``): in a
source checkout numba writes its cache into ``__pycache__`` beside these files; in a
read-only install it falls back to a user cache folder (``NUMBA_CACHE_DIR`` overrides both).
Importing the package compiles nothing; no numba threading layer is used.
"""

from exo_ilc.dynamics.compiled.generic import (
    PARALLEL_MIN_STATES,
    forward_dynamics,
    inverse_dynamics,
    inverse_dynamics_batch,
    mass_matrix,
    terms,
    terms_batch,
)
from exo_ilc.dynamics.compiled.packing import (
    NCOL,
    PRISMATIC,
    REVOLUTE,
    is_serial_3r,
    pack_model,
    same_geometry,
    stack_models,
)
from exo_ilc.dynamics.compiled.serial3r import pack3
from exo_ilc.dynamics.compiled.trial import trial, trial_batch, trial_counted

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
