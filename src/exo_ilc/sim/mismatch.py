"""How wrong the controller's nominal arm is for a patient: torque and gain mismatch.

Both compare the nominal model with the patient's true arm along a reference (Pinocchio's
RNEA and CRBA on each); a cohort reports them beside each patient's learning
(:mod:`exo_ilc.studies.cohort`).
"""

from __future__ import annotations

import math

import numpy as np

from exo_ilc.dynamics.rigid_body import inverse_dynamics_along

__all__ = ["torque_mismatch", "gain_mismatch"]


def torque_mismatch(arms, reference) -> float:
    """How wrong the nominal model's torques are for this patient, along the reference.

    Parameters
    ----------
    arms : ScenarioArms
        Nominal and true (patient) arm.
    reference : Reference

    Returns
    -------
    float
        ``||tau_nom - tau_true|| / ||tau_true||`` with ``tau = RNEA(q_d, qd_d, qdd_d)`` of each
        model at every sample (Frobenius norms over samples and joints): the relative error
        of the computed-torque inner loop of eq. (9) that learning has to make up for.
    """
    ref = reference
    tn = inverse_dynamics_along(arms.nominal, ref.q, ref.qd, ref.qdd)
    tt = inverse_dynamics_along(arms.patient, ref.q, ref.qd, ref.qdd)
    diff = total = 0.0  # sample by sample, in order: the same sums as before
    for a, b in zip(tn, tt, strict=True):
        diff += float(np.dot(a - b, a - b))
        total += float(np.dot(b, b))
    return math.sqrt(diff / total) if total > 0 else 0.0


def gain_mismatch(arms, reference, stride: int = 10) -> float:
    """How far the computed-torque loop is from the unit gain the learning laws assume.

    With the robot's torque ``v = A_nom(q) u + n_nom(q, qd)`` (eq. 9) the patient's arm moves
    with ``qdd = G(q) u + A_true(q)^-1 (n_nom - n_true)``, ``G = A_true^-1 A_nom``: the laws
    are designed for ``qdd = u`` (eq. 18), i.e. ``G = I``.

    Parameters
    ----------
    arms : ScenarioArms
    reference : Reference
    stride : int
        Evaluate at every ``stride``-th sample of the reference (it is smooth).

    Returns
    -------
    float
        ``max_k ||G(q_d[k]) - I||_2`` over the evaluated samples.
    """
    import pinocchio as pin

    nom, true = arms.nominal.model, arms.patient.model
    dn, dt = nom.createData(), true.createData()
    worst = 0.0
    eye = np.eye(nom.nv)
    for q in reference.q[::stride]:
        a_nom = pin.crba(nom, dn, q)
        a_true = pin.crba(true, dt, q)
        a_nom = np.triu(a_nom) + np.triu(a_nom, 1).T  # symmetric whatever CRBA fills
        a_true = np.triu(a_true) + np.triu(a_true, 1).T
        worst = max(worst, float(np.linalg.norm(np.linalg.solve(a_true, a_nom) - eye, 2)))
    return worst
