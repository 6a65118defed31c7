"""The patient's increment (control/increment.py) and the laws on it (control/increment_ilc.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.increment import IncrementEstimator, hat_basis
from exo_ilc.control.increment_ilc import IncrementILC
from exo_ilc.control.torque_limits import TorqueMap
from exo_ilc.errors import UpdateRefused


def _smooth_signal(rng, N, n, dt):
    """A random smooth motion (sum of a few sines) with its exact derivatives."""
    t = np.arange(N) * dt
    q, qd, qdd = (np.zeros((N, n)) for _ in range(3))
    for i in range(n):
        for _ in range(4):
            a, w, p = rng.normal(0, 0.05), rng.uniform(5, 60), rng.uniform(0, 2 * np.pi)
            q[:, i] += a * np.sin(w * t + p)
            qd[:, i] += a * w * np.cos(w * t + p)
            qdd[:, i] -= a * w * w * np.sin(w * t + p)
    return q, qd, qdd


def _truth(N, n, knots, rng):
    phi = hat_basis(N, knots)
    parts = []
    for scale in (1.0, 5.0, 50.0):  # M, C, K
        at_knots = rng.normal(0, scale, (knots, n, n)) + 3 * scale * np.eye(n)
        parts.append(np.einsum("sj,jab->sab", phi, at_knots))
    return parts


def test_estimator_recovers_a_time_varying_patient_from_trial_pairs():
    rng = np.random.default_rng(3)
    N, n, dt, knots = 600, 3, 2e-3, 5
    M, C, K = _truth(N, n, knots, rng)
    offset = rng.normal(0, 10, (N, n))  # what repeats in every trial (gravity, eta...)
    est = IncrementEstimator(N, n, dt, knots=knots, prior_weight=1e-9, smoothness=0.0)
    for _ in range(6):
        q, qd, qdd = _smooth_signal(rng, N, n, dt)
        tau = offset + np.einsum("sab,sb->sa", M, qdd)
        tau += np.einsum("sab,sb->sa", C, qd) + np.einsum("sab,sb->sa", K, q)
        est.add(q, qd, qdd, tau)
    prior = tuple(np.zeros((N, n, n)) for _ in range(3))
    inc = est.fit(prior)
    for fitted, true in zip((inc.M, inc.C, inc.K), (M, C, K), strict=True):
        assert np.linalg.norm(fitted - true) / np.linalg.norm(true) < 0.01
    assert inc.pairs == 5 and inc.residual < 1e-3


def test_estimator_is_the_prior_before_a_pair():
    N, n = 50, 2
    est = IncrementEstimator(N, n, 1e-2)
    prior = tuple(np.full((N, n, n), float(v)) for v in (1, 2, 3))
    inc = est.fit(prior)
    assert inc.pairs == 0 and np.array_equal(inc.M, prior[0]) and np.array_equal(inc.K, prior[2])
    z = np.ones((N, n))
    est.add(z, z, z, z)
    assert est.fit(prior).pairs == 0


def test_estimator_refuses_a_non_finite_trial_naming_the_sample():
    N, n = 40, 2
    est = IncrementEstimator(N, n, 1e-2)
    z = np.zeros((N, n))
    bad = z.copy()
    bad[17, 1] = np.nan
    with pytest.raises(Exception, match="qdd is not finite at sample 17"):
        est.add(z, z, bad, z)


class _LinearPatient:
    """A linear time-varying patient M q'' + C q' + K q = tau under computed torque + PD.

    The controller's model ``A`` is 30 % off the patient's M (and knows no C, K); the trial
    is the exact zero-order-hold sampling of the continuous loop.
    """

    def __init__(self, N=400, n=2, dt=2e-3, seed=0):
        rng = np.random.default_rng(seed)
        self.N, self.n, self.dt = N, n, dt
        t = np.arange(N) * dt
        s = (1 + 0.3 * np.sin(2 * np.pi * t / t[-1]))[:, None, None]
        base = np.array([[1.0, 0.2], [0.2, 0.5]])[:n, :n]
        self.M = s * base
        self.C = np.broadcast_to(2.0 * np.eye(n), (N, n, n)).copy()
        self.K = np.broadcast_to(30.0 * np.eye(n), (N, n, n)).copy()
        self.A = 0.7 * self.M  # the controller's (wrong) model
        self.fb = PDFeedback(np.full(n, 400.0), np.full(n, 40.0))
        self.q_ref = 0.3 * np.outer(np.sin(np.pi * t / t[-1]) ** 2, np.ones(n))
        self.qd_ref = np.gradient(self.q_ref, dt, axis=0)
        self.qdd_ref = np.gradient(self.qd_ref, dt, axis=0)
        self.t = t
        _ = rng

    def linearize(self, q, qd, a):
        zero = np.zeros((self.N, self.n, self.n))
        return TorqueMap(self.A, np.zeros((self.N, self.n)), np.inf, zero, zero)

    def run(self, u_ff):
        N, n, dt = self.N, self.n, self.dt
        kp, kv = self.fb.kp, self.fb.kv
        x = np.zeros(2 * n)
        q, qd, qdd, u, tau = (np.zeros((N, n)) for _ in range(5))
        for k in range(N):
            q[k], qd[k] = x[:n], x[n:]
            u[k] = u_ff[k] + kp * (self.q_ref[k] - q[k]) + kv * (self.qd_ref[k] - qd[k])
            tau[k] = self.A[k] @ u[k]
            Minv = np.linalg.inv(self.M[k])
            qdd[k] = Minv @ (tau[k] - self.C[k] @ qd[k] - self.K[k] @ q[k])
            Z = np.zeros((3 * n, 3 * n))
            Z[:n, n : 2 * n] = np.eye(n)
            Z[n : 2 * n, :n] = -Minv @ self.K[k]
            Z[n : 2 * n, n : 2 * n] = -Minv @ self.C[k]
            Z[n : 2 * n, 2 * n :] = Minv
            E = expm(Z * dt)
            x = E[: 2 * n, : 2 * n] @ x + E[: 2 * n, 2 * n :] @ tau[k]
        return TrialData(
            self.t, q, qd, qdd, u, u_ff, self.q_ref, self.qd_ref, self.qdd_ref, tau=tau
        )


def test_increment_ilc_decreases_the_error_every_trial_with_a_30_percent_wrong_model():
    p = _LinearPatient()
    law = IncrementILC(p.linearize, p.fb, p.dt, p.N)
    u = np.zeros((p.N, p.n))
    errors = []
    for _ in range(6):
        trial = p.run(u)
        errors.append(float(np.abs(trial.e).max()))
        u = law.update(trial).u_ff
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 1e-3 * errors[0], errors


def test_a_step_that_made_the_error_worse_restarts_from_the_best_trial_at_half_scale():
    p = _LinearPatient()
    law = IncrementILC(p.linearize, p.fb, p.dt, p.N)
    first = p.run(np.zeros((p.N, p.n)))
    law.update(first)
    worse = p.run(np.full((p.N, p.n), 50.0))  # a feedforward far off: the error grows
    assert np.abs(worse.e).max() > np.abs(first.e).max()
    update = law.update(worse)
    assert update.info["from_best_trial"][0] == 1.0 and update.info["step_scale"][0] == 0.5
    again = law.update(worse)  # the same trial again: a new, shorter proposal, never the same
    assert again.info["step_scale"][0] == 0.25
    assert not np.array_equal(again.u_ff, update.u_ff)


def test_a_non_finite_linearization_is_a_refused_update_not_a_traceback():
    p = _LinearPatient(N=60)

    def broken(q, qd, a):
        bad = np.full((p.N, p.n, p.n), np.nan)
        return TorqueMap(bad, np.zeros((p.N, p.n)), np.inf)

    law = IncrementILC(broken, p.fb, p.dt, p.N)
    trial = p.run(np.zeros((p.N, p.n)))
    with pytest.raises(UpdateRefused, match="no model"):
        law.update(trial)


def test_the_batched_matrix_exponential_equals_scipys():
    from scipy.linalg import expm

    from exo_ilc.control.increment import expm_batched

    rng = np.random.default_rng(5)
    for scale in (1e-3, 1.0, 40.0):
        Z = rng.normal(size=(50, 9, 9)) * scale
        want = expm(Z)
        got = expm_batched(Z)
        assert np.abs(got - want).max() <= 1e-11 * np.abs(want).max()


def test_the_prediction_of_the_next_trial_is_the_linear_model_of_the_patient():
    p = _LinearPatient()
    law = IncrementILC(p.linearize, p.fb, p.dt, p.N)
    assert law.predicted_error(np.zeros((p.N, p.n))) is None  # no model before an update
    u = np.zeros((p.N, p.n))
    for _ in range(3):
        trial = p.run(u)
        u = law.update(trial).u_ff
    expected, spread = law.predicted_error(u)
    actual = p.run(u).e
    change = np.abs(expected - trial.e).max()
    assert spread == pytest.approx(0.75 * change)
    # a linear patient (M varying as a sine, fitted on 5 knots): the prediction holds to 10 %
    assert np.abs(actual - expected).max() < 0.1 * change


def test_a_fitted_mass_that_destabilises_the_sampled_loop_is_drawn_to_the_prior_only_there():
    from exo_ilc.control.increment import Increment, increment_closed_loop, stable_closed_loop

    N, n, dt = 400, 2, 0.002
    eye = np.broadcast_to(np.eye(n), (N, n, n))
    A0 = 0.05 * eye  # the controller's (and the prior's) mass
    kp, kv = 2500.0, 100.0
    T_q, T_v = -kp * A0, -kv * A0
    prior = (A0.copy(), np.zeros((N, n, n)), np.zeros((N, n, n)))
    M = A0.copy()
    M[150:200] = 0.05 * A0[150:200]  # 5 % of the mass where the data said little
    fitted = Increment(M, np.zeros((N, n, n)), np.zeros((N, n, n)), 3, 0.1)
    # the sampled PD on a twentieth of the mass: Kv dt A/M = 4 > 2, unstable every sample there
    raw = increment_closed_loop(fitted, A0, T_q, T_v, dt)
    assert np.abs(np.linalg.eigvals(raw.A[160])).max() > 1.5
    lifted, kept, weight = stable_closed_loop(fitted, prior, A0, T_q, T_v, dt, growth=0.005)
    radius = np.abs(np.linalg.eigvals(lifted.A)).max(axis=1)
    assert radius.max() <= 1.005
    assert 0.0 <= weight < 1.0
    # away from the unstable stretch (and its window) the estimate is kept as fitted
    np.testing.assert_array_equal(kept.M[:140], M[:140])
    np.testing.assert_array_equal(kept.M[210:], M[210:])
    assert np.all(kept.M[160, 0, 0] > M[160, 0, 0])
    # a response to a constant input stays bounded (it grew without bound before)
    u = np.ones((N, n))
    assert np.abs(lifted.P(u)).max() < 1.0
    with np.errstate(all="ignore"):
        assert not np.abs(raw.P(u)).max() < 1.0
