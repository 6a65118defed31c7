"""The Pinocchio engine: the nonlinear closed-loop trial as a loop of Pinocchio calls.

What ``engine="pinocchio"`` of :class:`~exo_ilc.sim.nonlinear.NonlinearPlant` runs: the
computed torque by one RNEA of the nominal model per RK4 stage, the patient's motion by its
ABA, every stage written out (no function call per stage) and the state bound checked every
64 samples. The plain reference the engines are tested against is
:func:`exo_ilc.sim.engines.reference.reference_trial`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from exo_ilc.sim.plant import StateBound, first_violation

__all__ = ["pinocchio_trial"]


def pinocchio_trial(
    nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd
):
    """One trial of the nonlinear closed loop by Pinocchio's RNEA and ABA.

    Parameters
    ----------
    nominal, patient : pinocchio.Model
        The controller's model (computed torque, eq. 9) and the arm that moves.
    w, eta, tau_patient, limit, q0, qd0, kp, kv, dt, max_q, max_qd
        As in :func:`exo_ilc.sim.engines.reference.reference_trial`.

    Returns
    -------
    tuple
        As :func:`exo_ilc.sim.engines.reference.reference_trial`.
    """
    N, n = w.shape
    q, qd = q0, qd0
    h = dt
    h2, h6, hh6 = h / 2, h / 6, h * h / 6
    c3, c4 = h * h2 / 2, h * h2
    P, Pd = patient, patient.createData()
    Nm, Nd = nominal, nominal.createData()
    rnea, aba = pin.rnea, pin.aba
    lo = None if limit is None else -limit
    clip = np.clip
    # Everything per sample that does not depend on the state, precomputed:
    # u_k = w_k - Kp q - Kv qd with w_k = u_ff[k] + Kp q_d[k] + Kv qd_d[k].
    W = list(w)
    ETA = list(eta)
    TP = None if tau_patient is None else list(tau_patient)
    Q, QD, QDD, U, V, S = [], [], [], [], [], []
    bound = StateBound(max_q, max_qd)
    check_every = 64
    tp = None
    bad = None
    for k in range(N):
        u = W[k] - kp * q - kv * qd
        et = ETA[k]
        v = rnea(Nm, Nd, q, qd, u)
        if lo is not None:
            vc = clip(v, lo, limit)
            S.append(vc != v)
            v = vc
        if TP is not None:
            tp = TP[k]
        a1 = aba(P, Pd, q, qd, v if tp is None else v + tp) + et
        Q.append(q)
        QD.append(qd)
        QDD.append(a1)
        U.append(u)
        V.append(v)
        if k == N - 1:
            break
        # RK4 with u, eta and tau_patient held over the step; computed torque at every
        # stage (clipped, plus the patient's torque), written out: no call per stage.
        qd2 = qd + h2 * a1
        q2 = q + h2 * qd
        t = rnea(Nm, Nd, q2, qd2, u)
        if lo is not None:
            t = clip(t, lo, limit)
        a2 = aba(P, Pd, q2, qd2, t if tp is None else t + tp) + et
        qd3 = qd + h2 * a2
        q3 = q2 + c3 * a1
        t = rnea(Nm, Nd, q3, qd3, u)
        if lo is not None:
            t = clip(t, lo, limit)
        a3 = aba(P, Pd, q3, qd3, t if tp is None else t + tp) + et
        qd4 = qd + h * a3
        ql = q + h * qd
        q4 = ql + c4 * a2
        t = rnea(Nm, Nd, q4, qd4, u)
        if lo is not None:
            t = clip(t, lo, limit)
        a4 = aba(P, Pd, q4, qd4, t if tp is None else t + tp) + et
        q = ql + hh6 * (a1 + a2 + a3)
        qd = qd + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        if k % check_every == 0 or k == N - 2:
            s = abs(q).max()
            sd = abs(qd).max()
            if not (s <= max_q and sd <= max_qd):  # also catches NaN
                bad = first_violation(np.array(Q + [q]), np.array(QD + [qd]), bound)
                break
    # One concatenation per signal (np.array of a list of rows is ~2x slower).
    Q, QD, QDD, U, V = (np.concatenate(x).reshape(-1, n) for x in (Q, QD, QDD, U, V))
    S = np.concatenate(S).reshape(-1, n) if S else np.zeros((len(Q), n), dtype=bool)
    if bad is None:
        bad = first_violation(Q, QD, bound)  # between two checks: the first sample exactly
    out = [Q, QD, QDD, U, V, S]
    if bad is not None:  # as the compiled engine: zeros from the first bad sample on
        for i, x in enumerate(out):
            full = np.zeros((N, n), dtype=x.dtype)
            full[:bad] = x[:bad]
            out[i] = full
    nsat = int(out[5].any(axis=1).sum())
    return (*out, -1 if bad is None else int(bad), nsat)
