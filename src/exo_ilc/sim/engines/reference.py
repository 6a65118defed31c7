"""The reference engine: the nonlinear closed-loop trial written for reading.

Not fast and not written like the compiled kernels: per-state Pinocchio calls and the
textbook RK4 on the state ``x = (q, qd)``, so that the engines users run
(:func:`~exo_ilc.dynamics.compiled.trial.trial_counted`,
:func:`~exo_ilc.sim.engines.pinocchio.pinocchio_trial`) have an independent oracle
(``tests/test_engines.py``). At sample k, with the state x_k measured:

* the outer loop ``u = w[k] - Kp q - Kv qd`` (``w[k] = u_ff[k] + Kp q_d[k] + Kv qd_d[k]``),
  held over ``[t_k, t_k + dt)`` with ``eta[k]`` and ``tau_patient[k]``;
* the robot's torque, computed torque on the nominal model (eq. 9),
  ``v = clip(A_nom(q) u + n_nom(q, qd))`` -- one ``pinocchio.rnea`` call;
* the patient's acceleration ``qdd = A_pat(q)^-1 (v + tau_patient[k] - n_pat(q, qd)) +
  eta[k]`` -- ``pinocchio.crba`` and ``pinocchio.rnea`` on the patient, one linear solve;
* ``x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k_i = f(stage state)``, v
  re-evaluated at every stage.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["reference_trial"]


def reference_trial(
    nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd
):
    """One trial of the nonlinear closed loop (see the module notes).

    Parameters
    ----------
    nominal, patient : pinocchio.Model or ArmModel
        The controller's model and the arm that moves.
    w : (N, n) array
        ``u_ff + Kp q_d + Kv qd_d`` per sample.
    kp, kv : (n,) arrays
        PD gains.
    eta : (N, n) array
        Generalized-acceleration disturbance per sample.
    tau_patient : (N, n) array or None
        The patient's torque per sample (None: zero).
    limit : (n,) array or None
        Effort limits of the robot's torque (None: no clipping).
    q0, qd0 : (n,) arrays
        Initial state.
    dt : float
        Sample time and RK4 step (s).
    max_q, max_qd : float
        The state bound; beyond it (or at NaN) the trial stops.

    Returns
    -------
    q, qd, qdd, u, v : (N, n) arrays
        State, first-stage acceleration, outer-loop input, the robot's torque; zero from the
        first sample out of bounds on.
    saturated : (N, n) bool array
        Where v was clipped.
    bad : int
        -1, or the first sample out of bounds.
    saturated_samples : int
        Samples at which some torque was clipped.
    """
    nominal = getattr(nominal, "model", nominal)
    patient = getattr(patient, "model", patient)
    nominal_data, patient_data = nominal.createData(), patient.createData()
    N, n = np.shape(w)
    if tau_patient is None:
        tau_patient = np.zeros((N, n))

    def robot_torque(q, qd, u):
        v = pin.rnea(nominal, nominal_data, q, qd, u)  # A_nom(q) u + n_nom(q, qd)
        if limit is None:
            return v, np.zeros(n, dtype=bool)
        clipped = np.clip(v, -limit, limit)
        return clipped, clipped != v

    def acceleration(q, qd, tau, k):
        A = pin.crba(patient, patient_data, q)
        A = np.triu(A) + np.triu(A, 1).T
        n_pat = pin.rnea(patient, patient_data, q, qd, np.zeros(n))
        return np.linalg.solve(A, tau + tau_patient[k] - n_pat) + eta[k]

    def f(x, u, k):
        q, qd = x[:n], x[n:]
        v, saturated = robot_torque(q, qd, u)
        qdd = acceleration(q, qd, v, k)
        return np.concatenate([qd, qdd]), v, saturated

    def inside(x):
        return bool(np.all(np.abs(x[:n]) <= max_q) and np.all(np.abs(x[n:]) <= max_qd))

    Q, QD, QDD, U, V = (np.zeros((N, n)) for _ in range(5))
    S = np.zeros((N, n), dtype=bool)
    x = np.concatenate([q0, qd0]).astype(float)
    bad = -1 if inside(x) else 0
    for k in range(N if bad < 0 else 0):
        q, qd = x[:n], x[n:]
        u = w[k] - kp * q - kv * qd
        k1, v, saturated = f(x, u, k)
        Q[k], QD[k], QDD[k], U[k], V[k], S[k] = q, qd, k1[n:], u, v, saturated
        if k == N - 1:
            break
        k2 = f(x + dt / 2 * k1, u, k)[0]
        k3 = f(x + dt / 2 * k2, u, k)[0]
        k4 = f(x + dt * k3, u, k)[0]
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not inside(x):
            bad = k + 1
            break
    return Q, QD, QDD, U, V, S, bad, int(S.any(axis=1).sum())
