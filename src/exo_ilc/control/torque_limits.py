"""The actuators' torque limits along a trial, and the feedforwards they allow.

Never imports Pinocchio or a simulator: the torque map along a trial is handed in by the sim
layer as data (:class:`TorqueMap`), through a callable ``torque_map(trial) -> TorqueMap``
(see :class:`exo_ilc.sim.torque_map.ComputedTorqueMap`).

* :class:`TorqueMap` -- the computed-torque map of eq. (9) along a trial,
  ``tau_k = A_k a_k + c_k`` with ``A_k = Â(q_k)``, ``c_k = n̂(q_k, qd_k)`` and
  ``a_k = u_ff[k] + u_fb[k]`` the outer-loop command (linear in u_ff at the given state),
  plus the torque limits the next trial will have.
* :func:`project_to_torque_limits` -- the projection of a command onto the torque box at
  each sample (closed form in the torque metric).
* :func:`project_feedforward` -- the same projection with an optional bound on the change of
  torque from a previous feedforward (N m per joint): the best feasible feedforward.
* :func:`torque_excess` -- how far, and on how many samples, torques leave their limits.
* :func:`hold_saturated_torques` -- conditional integration in the actuators' coordinates:
  the part of a learning step that asks a clipped actuator for more is removed.
* :func:`saturation_mask`, :func:`effective_command` -- where a trial saturated, and the
  command that, unclipped, gives the torque the actuators applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_ilc.control.base import TrialData
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "TorqueMap",
    "project_to_torque_limits",
    "project_feedforward",
    "torque_excess",
    "hold_saturated_torques",
    "saturation_mask",
    "effective_command",
    "LIMIT_RTOL",
]

#: Relative room below a limit that :func:`project_feedforward` aims for by default: the
#: torque recomputed another way (RNEA instead of the map's matrices) differs by rounding,
#: and must not come out over the limit by it (4e-9 N m on a 4 N m limit).
LIMIT_RTOL = 1e-9


@dataclass(frozen=True)
class TorqueMap:
    """The computed-torque map along one trial, ``tau_k = A_k a_k + c_k``, and the limits.

    Attributes
    ----------
    A : (N, n, n) array
        Â(q_k), the nominal mass matrix along the trial (CRBA).
    c : (N, n) array
        n̂(q_k, qd_k), nominal Coriolis + gravity along the trial (RNEA), N m.
    limit : (n,) or (N, n) array
        Torque limits (N m, > 0) of the *next* trial: ``|tau_k| <= limit``.
    dq, dv : (N, n, n) arrays or None
        d tau / d q and d tau / d qd at (q_k, qd_k, a_k) (RNEA derivatives). None: the map
        is linearized at the given state only (``tau`` linear in ``a`` with the state
        frozen), which is what the learning law uses; with them the torque is linearized
        in the state as well (sequential QP for the best feasible input).
    """

    A: np.ndarray
    c: np.ndarray
    limit: np.ndarray
    dq: np.ndarray | None = None
    dv: np.ndarray | None = None

    def __post_init__(self):
        A, c = np.asarray(self.A, float), np.asarray(self.c, float)
        if A.ndim != 3 or A.shape[1] != A.shape[2] or c.shape != A.shape[:2]:
            raise ExoIlcInputError(
                f"torque map: A must be (N, n, n), c (N, n): {A.shape}, {c.shape}"
            )
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(c))):
            raise ExoIlcInputError("torque map: A and c must be finite")
        limit = np.broadcast_to(np.asarray(self.limit, float), c.shape)
        if not np.all(limit > 0):
            raise ExoIlcInputError("torque map: limits must be positive")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "limit", limit)
        for name in ("dq", "dv"):
            d = getattr(self, name)
            if d is not None:
                d = np.asarray(d, float)
                if d.shape != A.shape:
                    raise ExoIlcInputError(f"torque map: {name} must have shape {A.shape}")
                object.__setattr__(self, name, d)

    def torque(self, a: np.ndarray) -> np.ndarray:
        """tau_k = A_k a_k + c_k for commands a (N, n).

        Parameters
        ----------
        a : (N, n) array
            Outer-loop commands (rad/s^2).
        """
        return np.einsum("kij,kj->ki", self.A, a) + self.c


def saturation_mask(trial: TrialData, limit=None, tol: float = 1e-9) -> np.ndarray | None:
    """(N, n) bool mask of the samples where the actuators saturated in a trial.

    Uses ``trial.saturated`` when the plant recorded it; otherwise, with the applied torque
    ``trial.tau`` and the limits, the samples where ``|tau| >= limit - tol``. None when the
    trial carries neither (a plant without actuators).

    Parameters
    ----------
    trial : TrialData
    limit : (n,) or (N, n) array_like, optional
        Torque limits (N m), used with ``trial.tau``.
    tol : float
        Tolerance (N m) below the limit that still counts as saturated.
    """
    mask = getattr(trial, "saturated", None)
    if mask is not None:
        return np.asarray(mask, bool)
    tau = getattr(trial, "tau", None)
    if tau is None or limit is None:
        return None
    return np.abs(tau) >= np.asarray(limit, float) - tol


def project_to_torque_limits(a: np.ndarray, tmap: TorqueMap) -> np.ndarray:
    """The command nearest to ``a`` whose torque is within the limits, at each sample.

    ``argmin_b ||A_k (b - a_k)||^2  s.t. |A_k b + c_k| <= limit_k``: in the torque metric
    the feasible set is a box, so the projection clips the torque and maps it back,
    ``b_k = A_k^-1 (clip(A_k a_k + c_k) - c_k)`` (A_k is positive definite).

    Parameters
    ----------
    a : (N, n) array
        Outer-loop commands (rad/s^2).
    tmap : TorqueMap

    Returns
    -------
    (N, n) array
    """
    return project_feedforward(a, tmap, rtol=0.0)


def project_feedforward(
    u_ff: np.ndarray,
    tmap: TorqueMap,
    previous: np.ndarray | None = None,
    max_change=None,
    rtol: float = LIMIT_RTOL,
) -> np.ndarray:
    """The feedforward nearest to ``u_ff`` that the actuators can deliver along a trajectory.

    In the torque metric of the map (``||A_k (b_k - u_k)||``) at every sample: the torque
    ``A_k u_k + c_k`` is clipped to within ``max_change`` of the previous feedforward's
    torque (when both are given), then to ``(1 - rtol)`` times the limits, and mapped back.
    Both sets are boxes in torque coordinates, so this is the exact projection onto their
    intersection when it is not empty; when the previous torque is itself over a limit (the
    limits fell), the limit wins and the change is as small as the limit allows. Samples
    already feasible are returned unchanged (bit for bit).

    Parameters
    ----------
    u_ff : (N, n) array
        Feedforward (rad/s^2), e.g. a law's update.
    tmap : TorqueMap
        The map the feedforward's torque is taken through (along the last trial, or along
        the reference as a session's ``tau_ff``) and its limits.
    previous : (N, n) array, optional
        The feedforward the change is measured from (the one the last trial ran).
    max_change : float or (n,) array_like, optional
        Largest change of torque per sample from ``previous`` (N m per joint); None: no
        bound on the change.
    rtol : float
        Relative room kept below the limits (:data:`LIMIT_RTOL`; 0 projects onto the limits
        themselves, as :func:`project_to_torque_limits`).

    Returns
    -------
    (N, n) array
    """
    u_ff = np.asarray(u_ff, float)
    tau = tmap.torque(u_ff)
    target = tau
    if max_change is not None and previous is not None:
        before = tmap.torque(np.asarray(previous, float))
        step = np.broadcast_to(np.asarray(max_change, float), tau.shape[1:])
        target = np.clip(target, before - step, before + step)
    lim = (1.0 - rtol) * tmap.limit
    target = np.clip(target, -lim, lim)
    rows = np.flatnonzero((target != tau).any(axis=1))
    out = u_ff.copy()
    if rows.size:
        fix = (target - tau)[rows, :, None]
        out[rows] += np.linalg.solve(tmap.A[rows], fix)[..., 0]
    return out


def torque_excess(tau: np.ndarray, limit) -> tuple[np.ndarray, np.ndarray]:
    """How far torques leave their limits: per joint, the samples over and the worst excess.

    Parameters
    ----------
    tau : (N, n) array
        Torques (N m).
    limit : (n,) or (N, n) array_like
        Limits (N m, > 0): ``|tau| <= limit``.

    Returns
    -------
    samples : (n,) int array
        Samples with ``|tau| > limit`` (non-finite torques count as over).
    worst : (n,) array
        Largest ``|tau| - limit`` (N m; 0 where nothing is over, inf where not finite).
    """
    tau = np.asarray(tau, float)
    over = np.abs(tau) - np.broadcast_to(np.asarray(limit, float), tau.shape)
    over = np.where(np.isfinite(tau), over, np.inf)
    return (over > 0).sum(axis=0), np.maximum(over, 0.0).max(axis=0)


def hold_saturated_torques(
    step: np.ndarray, A: np.ndarray, saturated: np.ndarray, sign: np.ndarray
) -> np.ndarray:
    """A learning step without the part that asks a clipped actuator for more torque.

    Conditional integration in the actuators' own coordinates: at every sample k and joint i
    whose torque was clipped in the last trial (at ``sign[k, i]`` times its limit), the
    torque change of the step, ``dtau_k = A_k step_k``, may not push joint i further into
    the clip; that component is set to zero, the other joints' torque changes are kept, and
    the result is mapped back, ``step'_k = A_k^-1 dtau'_k``. A step that unwinds (of the
    sign opposite to the clipped torque's) is let through. Per joint in acceleration
    coordinates (``AntiWindup(mode="freeze")``) the coupling of the computed-torque map
    (eq. 9: the shoulder's and the elbow's accelerations share the torque of both) lets a
    frozen joint's torque keep growing through the other joints' steps; in torque
    coordinates it cannot. In the torque metric this is the projection of the step onto
    ``{d : sign_ki (A_k d)_i <= 0 for the clipped (k, i)}`` (closed form: the set is a
    product of half-lines in torque coordinates).

    Parameters
    ----------
    step : (N, n) array
        The learning law's change of the feedforward (rad/s^2).
    A : (N, n, n) array
        Â(q_k) along the last trial.
    saturated : (N, n) bool array
        Where the last trial's torque was clipped.
    sign : (N, n) array
        Sign of the clipped torque (+1 at the upper limit, -1 at the lower).

    Returns
    -------
    (N, n) array
        The step, unchanged at every sample where nothing was clipped.
    """
    step = np.asarray(step, float)
    rows = np.flatnonzero(np.asarray(saturated, bool).any(axis=1))
    out = step.copy()
    if rows.size == 0:
        return out
    Ak = np.asarray(A, float)[rows]
    dtau = np.einsum("kij,kj->ki", Ak, step[rows])
    push = np.asarray(saturated, bool)[rows] & (dtau * np.asarray(sign, float)[rows] > 0)
    dtau[push] = 0.0
    out[rows] = np.linalg.solve(Ak, dtau[..., None])[..., 0]
    return out


def effective_command(trial: TrialData, tmap: TorqueMap) -> np.ndarray:
    """The command that, unclipped, gives the torque the actuators applied in a trial.

    ``a_eff_k = a_k + A_k^-1 (tau_applied_k - (A_k a_k + c_k))`` with ``a = u_ff + u_fb``:
    where nothing saturated it is the command itself; where the torque was clipped it is
    the command whose computed torque is the clipped one. The trial is what a plant without
    limits would have done under ``u_ff + (a_eff - a)`` (the same torques, so the same
    motion), which makes the lifted model of the update exact around the trial: the last
    trial's input, so rebased, is feasible and a constrained update cannot raise the cost
    on the model. ``tau_applied`` is ``trial.tau`` when the plant recorded it, otherwise the
    commanded torque clipped at ``tmap.limit``.

    Parameters
    ----------
    trial : TrialData
    tmap : TorqueMap
        The computed-torque map along the trial.
    """
    tau_cmd = tmap.torque(trial.u)
    tau = getattr(trial, "tau", None)
    applied = np.clip(tau_cmd, -tmap.limit, tmap.limit) if tau is None else tau
    return trial.u + np.linalg.solve(tmap.A, (applied - tau_cmd)[..., None])[..., 0]
