"""Feasibility before a trial runs: the reference or a learned input against the arm's limits.

Does either ask for more range, speed or torque than the arm has?

:func:`check_feasibility` compares, sample by sample,

* the reference's positions with the URDF range (``model.lowerPositionLimit`` /
  ``upperPositionLimit``) and its speeds with ``model.velocityLimit``;
* the torque the motion needs along the reference, ``tau = A(q_d) (qdd_d - eta) + n(q_d,
  qd_d)`` by RNEA of the patient's (or nominal) model, with the effort limits (the URDF's
  ``model.effortLimit`` or the scenario's);
* with a learned feedforward u_ff: the motion the computed-torque loop would make on the
  model (the PD-closed linearized loop of eq. 18, exact when the model is right and nothing
  saturates), its range and speeds, and the torque it commands, ``A(q)(u_ff + u_fb) +
  n(q, qd)``.

Each violated (quantity, joint) is reported once, with the first time it happens, the time of
the worst excess and the amount (:class:`Violation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_ilc.control.base import PDFeedback
from exo_ilc.dynamics.rigid_body import ArmModel, inverse_dynamics_along
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference

__all__ = ["Violation", "check_feasibility", "required_torque"]

_UNITS = {"position": "rad", "velocity": "rad/s", "torque": "N m"}


@dataclass(frozen=True)
class Violation:
    """One quantity of one joint beyond its limit.

    Attributes
    ----------
    source : {"reference", "feedforward"}
        What asked for it.
    quantity : {"position", "velocity", "torque"}
    joint : str
        Joint name.
    first_time : float
        First time it is beyond the limit (s).
    worst_time : float
        Time of the largest excess (s).
    value : float
        The value there (signed).
    limit : float
        The limit it exceeds (signed: the bound on the side it leaves).
    amount : float
        ``|value - limit|`` at the worst time, > 0.
    samples : int
        How many samples are beyond the limit.
    """

    source: str
    quantity: str
    joint: str
    first_time: float
    worst_time: float
    value: float
    limit: float
    amount: float
    samples: int

    def __str__(self) -> str:
        u = _UNITS[self.quantity]
        return (
            f"{self.source}: joint {self.joint!r} {self.quantity} {self.value:.4g} {u} at "
            f"t = {self.worst_time:.3f} s is beyond its limit {self.limit:.4g} {u} by "
            f"{self.amount:.4g} {u} (from t = {self.first_time:.3f} s, {self.samples} samples)"
        )


def required_torque(arm: ArmModel, q, qd, qdd) -> np.ndarray:
    """Inverse dynamics along sampled states, ``tau_k = A(q_k) qdd_k + n(q_k, qd_k)`` (RNEA).

    Parameters
    ----------
    arm : ArmModel
    q, qd, qdd : (N, n) arrays

    Returns
    -------
    (N, n) array
    """
    return inverse_dynamics_along(arm, q, qd, qdd)


def _excess(t, x, lo, hi, quantity, source, names, out):
    """Append one Violation per joint of x beyond [lo, hi]."""
    over = np.maximum(x - hi, 0.0)
    under = np.maximum(lo - x, 0.0)
    amount = np.maximum(over, under)
    for j in range(x.shape[1]):
        bad = np.flatnonzero(amount[:, j] > 0)
        if bad.size == 0:
            continue
        k = int(bad[np.argmax(amount[bad, j])])
        limit = hi[j] if over[k, j] > 0 else lo[j]
        out.append(
            Violation(
                source,
                quantity,
                names[j],
                float(t[bad[0]]),
                float(t[k]),
                float(x[k, j]),
                float(limit),
                float(amount[k, j]),
                int(bad.size),
            )
        )


def _limits(arm: ArmModel, effort_limit):
    m = arm.model
    lo, hi = np.array(m.lowerPositionLimit), np.array(m.upperPositionLimit)
    vel = np.array(m.velocityLimit)
    eff = np.array(m.effortLimit) if effort_limit is None else np.asarray(effort_limit, float)
    if eff.shape != (arm.nq,) or not np.all(eff > 0):
        raise ExoIlcInputError(f"effort limits must be {arm.nq} positive numbers: {eff}")
    return lo, hi, vel, eff


def check_feasibility(
    arm: ArmModel,
    reference: Reference,
    effort_limit=None,
    eta: np.ndarray | None = None,
    u_ff: np.ndarray | None = None,
    feedback: PDFeedback | None = None,
) -> list[Violation]:
    """Everything the reference (and optionally a learned input) asks beyond the arm's limits.

    Parameters
    ----------
    arm : ArmModel
        The model to check against (the patient's when known, else the nominal one).
    reference : Reference
    effort_limit : (n,) array_like, optional
        Torque limits (N m); default the URDF's.
    eta : (N, n) array, optional
        Acceleration disturbance the actuators must also overcome (rad/s^2).
    u_ff : (N, n) array, optional
        A learned feedforward to check as well (needs ``feedback``).
    feedback : PDFeedback, optional

    Returns
    -------
    list of Violation
        Empty when everything is within the limits.
    """
    if reference.n != arm.nq:
        raise ExoIlcInputError(f"reference has {reference.n} joints, the arm {arm.nq}")
    lo, hi, vel, eff = _limits(arm, effort_limit)
    names = arm.joint_names
    t = reference.t
    eta = np.zeros_like(reference.q) if eta is None else np.asarray(eta, float)
    out: list[Violation] = []
    _excess(t, reference.q, lo, hi, "position", "reference", names, out)
    _excess(t, reference.qd, -vel, vel, "velocity", "reference", names, out)
    tau = required_torque(arm, reference.q, reference.qd, reference.qdd - eta)
    _excess(t, tau, -eff, eff, "torque", "reference", names, out)
    if u_ff is not None:
        if feedback is None:
            raise ExoIlcInputError("checking a feedforward needs the feedback gains")
        from exo_ilc.sim.linearized import LinearizedPlant

        u_ff = np.asarray(u_ff, float)
        data = LinearizedPlant(arm.nq).run_trial(u_ff, reference, feedback, eta=eta).data
        _excess(t, data.q, lo, hi, "position", "feedforward", names, out)
        _excess(t, data.qd, -vel, vel, "velocity", "feedforward", names, out)
        tau = required_torque(arm, data.q, data.qd, data.u)
        _excess(t, tau, -eff, eff, "torque", "feedforward", names, out)
    return out
