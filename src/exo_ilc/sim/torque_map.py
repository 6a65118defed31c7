"""The computed-torque map along a trial, from Pinocchio, for the constrained laws.

:class:`ComputedTorqueMap` is the callable a constrained law
(:class:`~exo_ilc.control.constrained.ConstrainedNormOptimal`, the ``project`` mode of
:class:`~exo_ilc.control.wrappers.AntiWindup`) is handed: ``tmap(trial)`` evaluates
``Â(q_k)`` (CRBA) and ``n̂(q_k, qd_k)`` (RNEA) of the controller's nominal model at every
sample of the trial just run and returns them with the torque limits of the next trial, as a
:class:`~exo_ilc.control.torque_limits.TorqueMap`. The control layer never sees Pinocchio.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from exo_ilc.control.base import TrialData
from exo_ilc.control.torque_limits import TorqueMap
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError

__all__ = ["ComputedTorqueMap", "torque_map_along", "FatigueSchedule", "torque_providers"]


def torque_map_along(
    arm: ArmModel, q: np.ndarray, qd: np.ndarray, limit, a: np.ndarray | None = None
) -> TorqueMap:
    """A(q_k), n(q_k, qd_k) along sampled states, and optionally the state derivatives.

    Parameters
    ----------
    arm : ArmModel
        The controller's nominal model.
    q, qd : (N, n) arrays
    limit : (n,) or (N, n) array_like
        Torque limits (N m).
    a : (N, n) array, optional
        Commands; when given, d tau / d q and d tau / d qd at (q_k, qd_k, a_k) are added
        (``pinocchio.computeRNEADerivatives``).

    Returns
    -------
    TorqueMap
    """
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    N, n = q.shape
    if n != arm.nq or qd.shape != q.shape:
        raise ExoIlcInputError(f"torque map: states must be (N, {arm.nq}), got {q.shape}")
    A, c = _mass_and_bias(arm, q, qd)
    dq, dv = (None, None) if a is None else _state_derivatives(arm, q, qd, a)
    return TorqueMap(A, c, limit, dq, dv)


def _mass_and_bias(arm: ArmModel, q, qd):
    """A(q_k) (CRBA, symmetrised) and n(q_k, qd_k) (RNEA) at every sample."""
    N, n = q.shape
    model, data = arm.model, arm.model.createData()
    A = np.empty((N, n, n))
    c = np.empty((N, n))
    crba, nle = pin.crba, pin.nonLinearEffects
    for k in range(N):
        A[k] = crba(model, data, q[k])  # upper triangle filled
        c[k] = nle(model, data, q[k], qd[k])
    return np.triu(A) + np.swapaxes(np.triu(A, 1), 1, 2), c  # symmetric, all samples at once


def _state_derivatives(arm: ArmModel, q, qd, a):
    """d tau / d q and d tau / d qd at (q_k, qd_k, a_k) (RNEA derivatives)."""
    N, n = q.shape
    model, data = arm.model, arm.model.createData()
    dq, dv = np.empty((N, n, n)), np.empty((N, n, n))
    for k in range(N):
        pin.computeRNEADerivatives(model, data, q[k], qd[k], a[k])
        dq[k], dv[k] = data.dtau_dq, data.dtau_dv
    return dq, dv


def linearize_provider(arm: ArmModel):
    """``linearize(q, qd, a) -> TorqueMap``: :func:`torque_map_along` on ``arm``, no limits.

    Parameters
    ----------
    arm : ArmModel
        The controller's nominal model.

    Returns
    -------
    callable
    """
    last: dict = {}  # A, n along the last (q, qd): the increment law asks twice per trial

    def linearize(q, qd, a) -> TorqueMap:
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        key = (q.shape, q.tobytes(), qd.tobytes())
        if last.get("key") != key:
            tmap = torque_map_along(arm, q, qd, np.inf)
            last.update(key=key, A=tmap.A, c=tmap.c)
        dq, dv = _state_derivatives(arm, q, qd, np.asarray(a, float))
        return TorqueMap(last["A"].copy(), last["c"].copy(), np.inf, dq, dv)

    return linearize


class ComputedTorqueMap:
    """``tmap(trial)``: the nominal computed-torque map along a trial, with the next limits.

    Parameters
    ----------
    arm : ArmModel
        The controller's nominal model (what the computed-torque loop of eq. 9 uses).
    effort_limit : (n,) array_like or callable
        Torque limits (N m) of the next trial, or a callable returning them (e.g. for
        limits that fall from trial to trial, a fatigue schedule).
    state_derivatives : bool
        Also linearize the torque in the state (d tau / d q, d tau / d qd by RNEA
        derivatives, default). Measured on ``weak_actuators``: with the state frozen the
        predicted torques are wrong by the gravity change of a 0.5 rad correction and the
        constrained law diverges (RMS error 0.171, 0.105, 0.110, 0.134, 0.200 rad over
        trials 1-5); linearized in the state it is monotone from trial 2 (0.171, 0.0432,
        0.0395, 0.0393, 0.0393 rad with margin 0.98) with no saturated sample.
    """

    def __init__(
        self,
        arm: ArmModel,
        effort_limit: np.ndarray | Callable[[], np.ndarray],
        state_derivatives: bool = True,
    ):
        self.arm = arm
        self.effort_limit = effort_limit
        self.state_derivatives = state_derivatives

    def limit(self) -> np.ndarray:
        """The torque limits of the next trial."""
        lim = self.effort_limit() if callable(self.effort_limit) else self.effort_limit
        return np.asarray(lim, float)

    def __call__(self, trial: TrialData) -> TorqueMap:
        """The torque map along the trial's measured states.

        Parameters
        ----------
        trial : TrialData
            The trial just run.
        """
        a = trial.u if self.state_derivatives else None
        return torque_map_along(self.arm, trial.q, trial.qd, self.limit(), a)


class FatigueSchedule:
    """Effort limits falling by a fixed fraction per trial: ``limit_k = (1 - rate)^(k-1) base``.

    A scenario hook for :func:`~exo_ilc.sim.learning.run_learning` (``before_trial``): called
    with (k, plant) before trial k, it sets ``plant.effort_limit``. :meth:`next_limit` is the
    limit of the trial after the last one set, what a constrained law plans for.

    Parameters
    ----------
    base : (n,) array_like
        Limits of trial 1 (N m).
    rate : float in [0, 1)
        Fraction lost per trial.
    """

    def __init__(self, base, rate: float):
        self.base = np.asarray(base, float)
        if not 0 <= rate < 1:
            raise ExoIlcInputError(f"nonlinear.effort_fatigue must be in [0, 1), got {rate!r}")
        self.rate = float(rate)
        self.k = 1

    def limit(self, k: int) -> np.ndarray:
        """Limits of trial k (1-based).

        Parameters
        ----------
        k : int
            Trial number (1-based).
        """
        return self.base * (1.0 - self.rate) ** (k - 1)

    def next_limit(self) -> np.ndarray:
        """Limits of the trial after the current one."""
        return self.limit(self.k + 1)

    def __call__(self, k: int, plant) -> None:
        """Set the plant's effort limits to those of trial k (the runner's per-trial hook).

        Parameters
        ----------
        k : int
            Trial number (1-based).
        plant : Plant
            The plant whose ``effort_limit`` is set.
        """
        self.k = int(k)
        plant.effort_limit = self.limit(k)


def torque_providers(arms, plant, fatigue: FatigueSchedule | None = None) -> dict:
    """The ``"trial_torque_map"`` provider of a nonlinear plant with actuator limits.

    The map along the last trial with the next trial's limits, for the constrained law and
    anti-windup (the ``"torque_map"`` of :func:`exo_ilc.sim.providers.law_providers` is another
    thing: the inverse map along the reference). Empty without saturation.

    Parameters
    ----------
    arms : ScenarioArms
        The controller's nominal model is ``arms.nominal``.
    plant : Plant
        A :class:`~exo_ilc.sim.nonlinear.NonlinearPlant` with ``saturate`` set, or any other
        plant (no provider).
    fatigue : FatigueSchedule, optional
        Falling limits: the map carries the next trial's.

    Returns
    -------
    dict
    """
    if not getattr(plant, "saturate", False):
        return {}
    limit = fatigue.next_limit if fatigue is not None else (lambda: plant.effort_limit)
    return {"trial_torque_map": ComputedTorqueMap(arms.nominal, limit)}
