"""The sampled closed loop of one trial, linearized along a trajectory: an LTV model.

One sample of the real loop (what :class:`~exo_ilc.sim.nonlinear.NonlinearPlant` integrates):
the outer-loop input ``u_k = u_ff[k] + Kp (q_d[k] - q_k) + Kv (qd_d[k] - qd_k)`` is held over
``[t_k, t_k+1)`` (zero-order hold); at every stage of one fixed-step RK4 step the
computed-torque inner loop of eq. (9), ``tau = A_c(q) u_k + n_c(q, qd)`` (the controller's
model c), drives the patient's forward dynamics ``qdd = FD_p(q, qd, tau) + eta``. Its
Jacobians with respect to the state x_k = (q_k, qd_k) and a feedforward change du_k give the
linear time-varying (LTV) model of trial-to-trial changes::

    dx_{k+1} = A_k dx_k + B_k du_k,      dy_k = C dx_k,   C = [I 0]  (positions),

with A_k (2n x 2n) and B_k (2n x n) from the chain rule through the four RK4 stages; every
stage's derivatives come from Pinocchio's analytic derivatives,
``computeABADerivatives`` (patient, d qdd / d(q, qd, tau)) and ``computeRNEADerivatives``
(controller, d tau / d(q, qd, u); d tau / d u = A_c(q)).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from exo_ilc.errors import ExoIlcInputError

__all__ = ["closed_loop_jacobians"]


def closed_loop_jacobians(
    patient: pin.Model,
    controller: pin.Model,
    dt: float,
    q: np.ndarray,
    qd: np.ndarray,
    u: np.ndarray,
    kp,
    kv,
    eta: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A_k, B_k of the sampled closed loop along a trajectory (see the module notes).

    Parameters
    ----------
    patient : pinocchio.Model
        The arm being driven (an estimate of the patient's).
    controller : pinocchio.Model
        The computed-torque loop's model (eq. 9).
    dt : float
        Sample time (s), also the RK4 step.
    q, qd : (N, n) arrays
        The trajectory's samples (rad, rad/s).
    u : (N, n) array
        The whole outer-loop input held over each sample, u_ff + PD feedback (rad/s^2).
    kp, kv : (n,) array_like
        PD gains of the outer loop (u depends on the state through them).
    eta : (N, n) array, optional
        Generalized-acceleration disturbance held over each sample (it moves the RK4
        stages, not the Jacobians' form).

    Returns
    -------
    A : (N, 2n, 2n) array
    B : (N, 2n, n) array
        ``x_{k+1} = A[k] x_k + B[k] du_k``; the last sample's pair maps beyond the trial.
    """
    q, qd, u = (np.asarray(x, float) for x in (q, qd, u))
    N, n = q.shape
    if qd.shape != (N, n) or u.shape != (N, n) or patient.nv != n or controller.nv != n:
        raise ExoIlcInputError(
            f"linearization needs q, qd, u of shape (N, {patient.nv}); got {q.shape}, "
            f"{qd.shape}, {u.shape}"
        )
    eta = np.zeros((N, n)) if eta is None else np.asarray(eta, float)
    kp = np.broadcast_to(np.asarray(kp, float), (n,))
    kv = np.broadcast_to(np.asarray(kv, float), (n,))
    K = np.hstack([np.diag(kp), np.diag(kv)])  # du/dx = -K
    h = float(dt)
    Fq, Fv, Fu = _stage_derivatives(patient, controller, h, q, qd, u, eta)
    return _through_the_stages(Fq, Fv, Fu, K, h)


def _stage_derivatives(patient, controller, h, q, qd, u, eta):
    """Per sample and RK4 stage: ``Fq, Fv`` = d a / d(q_s, qd_s) at fixed u, ``Fu`` = d a / d u.

    Each (N, 4, n, n); the stages are those of the step the plant takes from every sample.
    """
    N, n = q.shape
    pd, cd = patient.createData(), controller.createData()
    rnea, aba = pin.rnea, pin.aba
    rnea_d, aba_d = pin.computeRNEADerivatives, pin.computeABADerivatives
    Fq = np.empty((N, 4, n, n))
    Fv = np.empty((N, 4, n, n))
    Fu = np.empty((N, 4, n, n))
    for k in range(N):
        x_q, x_v, uk, et = q[k], qd[k], u[k], eta[k]

        def stage(qs, vs, s, k=k, uk=uk, et=et):
            tau = rnea(controller, cd, qs, vs, uk)
            dt_dq, dt_dv, Mc = rnea_d(controller, cd, qs, vs, uk)
            da_dq, da_dv, Minv = aba_d(patient, pd, qs, vs, tau)
            Fq[k, s] = da_dq + Minv @ dt_dq
            Fv[k, s] = da_dv + Minv @ dt_dv
            Fu[k, s] = Minv @ Mc
            return aba(patient, pd, qs, vs, tau) + et

        a1 = stage(x_q, x_v, 0)
        q2, v2 = x_q + 0.5 * h * x_v, x_v + 0.5 * h * a1
        a2 = stage(q2, v2, 1)
        q3, v3 = q2 + 0.25 * h * h * a1, x_v + 0.5 * h * a2
        a3 = stage(q3, v3, 2)
        q4, v4 = x_q + h * x_v + 0.5 * h * h * a2, x_v + h * a3
        stage(q4, v4, 3)
    return Fq, Fv, Fu


def _through_the_stages(Fq, Fv, Fu, K, h):
    """A, B from the stage derivatives: the chain rule through RK4, vectorized over samples.

    ``K`` = [diag(kp) diag(kv)] (du/dx = -K), ``h`` the step.
    """
    N, _, n, _ = Fq.shape
    eye, zero = np.eye(n), np.zeros((n, n))
    Iq = np.broadcast_to(np.hstack([eye, zero]), (N, n, 2 * n))  # d q / d x
    Iv = np.broadcast_to(np.hstack([zero, eye]), (N, n, 2 * n))  # d qd / d x
    mm = np.matmul

    def da(s, Dq, Dv, Eq, Ev):
        ax = mm(Fq[:, s], Dq) + mm(Fv[:, s], Dv) - mm(Fu[:, s], K)
        au = mm(Fq[:, s], Eq) + mm(Fv[:, s], Ev) + Fu[:, s]
        return ax, au

    Z = np.zeros((N, n, n))
    a1x, a1u = da(0, Iq, Iv, Z, Z)
    Dq2, Dv2 = Iq + 0.5 * h * Iv, Iv + 0.5 * h * a1x
    a2x, a2u = da(1, Dq2, Dv2, Z, 0.5 * h * a1u)
    Dq3, Dv3 = Dq2 + 0.25 * h * h * a1x, Iv + 0.5 * h * a2x
    a3x, a3u = da(2, Dq3, Dv3, 0.25 * h * h * a1u, 0.5 * h * a2u)
    Dq4, Dv4 = Iq + h * Iv + 0.5 * h * h * a2x, Iv + h * a3x
    a4x, a4u = da(3, Dq4, Dv4, 0.5 * h * h * a2u, h * a3u)
    A = np.empty((N, 2 * n, 2 * n))
    B = np.empty((N, 2 * n, n))
    A[:, :n] = Iq + h * Iv + (h * h / 6) * (a1x + a2x + a3x)
    A[:, n:] = Iv + (h / 6) * (a1x + 2 * (a2x + a3x) + a4x)
    B[:, :n] = (h * h / 6) * (a1u + a2u + a3u)
    B[:, n:] = (h / 6) * (a1u + 2 * (a2u + a3u) + a4u)
    return A, B
