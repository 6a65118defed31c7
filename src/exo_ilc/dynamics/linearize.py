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
    Stage by stage over all samples: one Pinocchio call of each kind per sample and stage,
    the products and the next stage's states batched over the samples.
    """
    N, n = q.shape
    Fq = np.empty((N, 4, n, n))
    Fv = np.empty((N, 4, n, n))
    Fu = np.empty((N, 4, n, n))
    a1 = _stage(patient, controller, q, qd, u, eta, (Fq, Fv, Fu), 0)
    q2, v2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
    a2 = _stage(patient, controller, q2, v2, u, eta, (Fq, Fv, Fu), 1)
    q3, v3 = q2 + 0.25 * h * h * a1, qd + 0.5 * h * a2
    a3 = _stage(patient, controller, q3, v3, u, eta, (Fq, Fv, Fu), 2)
    q4, v4 = q + h * qd + 0.5 * h * h * a2, qd + h * a3
    _stage(patient, controller, q4, v4, u, eta, (Fq, Fv, Fu), 3)
    return Fq, Fv, Fu


def _stage(patient, controller, qs, vs, u, eta, out, s):
    """RK4 stage ``s`` at every sample: its derivatives into ``out[...][:, s]``, its a (N, n).

    ``tau = RNEA_c(q_s, qd_s, u)`` (eq. 9), ``a = ABA_p(q_s, qd_s, tau) + eta``; ``Fq =
    d ABA / dq + A_p^-1 d tau / dq``, ``Fv`` likewise, ``Fu = A_p^-1 A_c``.
    """
    N, n = qs.shape
    pd, cd = patient.createData(), controller.createData()
    rnea, aba = pin.rnea, pin.aba
    rnea_d, aba_d = pin.computeRNEADerivatives, pin.computeABADerivatives
    da_dq, da_dv, Minv = (np.empty((N, n, n)) for _ in range(3))
    dt_dq, dt_dv, Mc = (np.empty((N, n, n)) for _ in range(3))
    a = np.empty((N, n))
    for k in range(N):
        x_q, x_v, uk = qs[k], vs[k], u[k]
        tau = rnea(controller, cd, x_q, x_v, uk)
        dt_dq[k], dt_dv[k], Mc[k] = rnea_d(controller, cd, x_q, x_v, uk)
        da_dq[k], da_dv[k], Minv[k] = aba_d(patient, pd, x_q, x_v, tau)
        a[k] = aba(patient, pd, x_q, x_v, tau)
    Fq, Fv, Fu = out
    Fq[:, s] = da_dq + Minv @ dt_dq
    Fv[:, s] = da_dv + Minv @ dt_dv
    Fu[:, s] = Minv @ Mc
    return a + eta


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
