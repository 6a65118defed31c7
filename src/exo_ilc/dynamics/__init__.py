"""Dynamics of the arm: rigid-body models, linearization and identification.

The package holds the rigid-body model by Pinocchio (:mod:`~exo_ilc.dynamics.rigid_body`:
mass matrix, nonlinear effects, forward and inverse dynamics, computed torque, per state and
along a trajectory), the paper's Rodrigues model (:mod:`~exo_ilc.dynamics.rodrigues`, eq.
1-5), the compiled kernels and the compiled trial (:mod:`~exo_ilc.dynamics.compiled`), friction
and passive joint moments (:mod:`~exo_ilc.dynamics.joint_models`), linearization along a
trajectory (:mod:`~exo_ilc.dynamics.linearize`), identification of the inertial parameters
from trial data (:mod:`~exo_ilc.dynamics.identification`, with the body parameters in
:mod:`~exo_ilc.dynamics.inertia`, its result in :mod:`~exo_ilc.dynamics.identified` and the
checks of measured data in :mod:`~exo_ilc.dynamics.trial_data`) and the cross-checks between
the models. It imports nothing from the control, sim or report layers.
"""
