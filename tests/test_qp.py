"""The constrained QP step: its KKT conditions and a dense independent solution, and the check
after the solver -- a solver stopped early never hands out a step whose predicted torque
leaves the limits (checked here independently, through dense lifted matrices and the torque
map), and a feasible step is left as the solver gave it."""

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.optimize import minimize

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.qp import LiftedQP
from exo_ilc.control.torque_limits import TorqueMap
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.sim.torque_map import ComputedTorqueMap
from exo_ilc.urdf import default_urdf

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
#: OSQP stopped long before it converges, unpolished: its iterate leaves the limits.
EARLY = {"max_iter": 50, "polishing": False, "eps_abs": 1e-2, "eps_rel": 1e-2}


@pytest.fixture(scope="module")
def clipped_trial():
    """Trial 1 (no feedforward) of a 1 s motion at 4 ms on the real arm, limits at 80 %."""
    arm = ArmModel.load(default_urdf())
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 1.0, 4e-3)
    free = NonlinearPlant(arm, arm).run_trial(np.zeros_like(ref.q), ref, FB)
    lim = 0.8 * np.abs(free.torque).max(axis=0)
    plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
    data = plant.run_trial(np.zeros_like(ref.q), ref, FB).data
    assert data.saturated.any()
    return arm, ref, lim, data


def _next_torque(data, tmap, u_next, dt):
    """The next trial's torque on the lifted model, from dense Toeplitz matrices (N m)."""
    N = data.t.size
    tau_cmd = np.einsum("kij,kj->ki", tmap.A, data.u) + tmap.c
    # the command whose computed torque is the applied one (the law's linearization point)
    a = data.u + np.linalg.solve(tmap.A, (data.tau - tau_cmd)[..., None])[..., 0]
    du = u_next - (data.u_ff + a - data.u)
    models = lifted_closed_loop(dt, FB.kp, FB.kv, N)
    dq = np.stack([m.dense() @ du[:, j] for j, m in enumerate(models)], axis=1)
    dv = np.stack([toeplitz(m.h_v, np.zeros(N)) @ du[:, j] for j, m in enumerate(models)], axis=1)
    a_next = a + du - FB.kp * dq - FB.kv * dv
    tau = np.einsum("kij,kj->ki", tmap.A, a_next) + tmap.c
    return tau + np.einsum("kij,kj->ki", tmap.dq, dq) + np.einsum("kij,kj->ki", tmap.dv, dv)


def test_a_solver_stopped_early_never_leaves_the_limits(clipped_trial):
    arm, ref, lim, data = clipped_trial
    tmap = ComputedTorqueMap(arm, lim)
    law = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, tmap, margin=0.995, solver=EARLY)
    up = law.update(data)
    info = law.last_info
    # over, it was solved again at a tighter tolerance, which stopped early as well
    assert info["retried"] and info["iterations"] == 2 * EARLY["max_iter"]
    assert "solved" in info["status"]
    assert info["limit_excess"].max() > 0.01  # the solver's own step was over (a real test)
    tau = _next_torque(data, tmap(data), up.u_ff, ref.dt)
    assert (np.abs(tau) > lim).sum() == 0  # not one sample over a limit
    assert np.all(np.abs(tau) <= 0.995 * lim + 1e-9)  # corrected samples keep the margin
    assert up.info["projected_samples"].sum() > 0


def test_a_loose_step_over_the_limits_is_solved_again_tighter(clipped_trial):
    arm, ref, lim, data = clipped_trial
    tmap = ComputedTorqueMap(arm, lim)
    loose = {"polishing": False, "eps_abs": 1e-2, "eps_rel": 1e-2}
    law = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, tmap, margin=0.995, solver=loose)
    up = law.update(data)
    info = law.last_info
    # the loose answer was over; solved again (100 x tighter, polished), nothing to correct
    assert info["retried"] and info["status"] == "solved"
    assert info["projected_samples"].sum() == 0
    assert (np.abs(_next_torque(data, tmap(data), up.u_ff, ref.dt)) > lim).sum() == 0
    best = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, tmap, margin=0.995).update(data)
    np.testing.assert_allclose(up.u_ff, best.u_ff, atol=0.05 * np.abs(best.u_ff).max())


def test_a_converged_step_is_left_as_the_solver_gave_it(clipped_trial):
    arm, ref, lim, data = clipped_trial
    tmap = ComputedTorqueMap(arm, lim)
    law = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, tmap, margin=0.995)
    up = law.update(data)
    info = law.last_info
    assert info["status"] == "solved"
    assert info["projected_samples"].sum() == 0 and info["limit_excess"].max() == 0
    x, N = info["x"], ref.t.size
    du = np.stack([x[3 * N * j : 3 * N * j + N] for j in range(3)], axis=1)
    a = data.u_ff + (up.u_ff - data.u_ff - du)  # the rebased feedforward
    np.testing.assert_array_equal(up.u_ff, a + du)
    assert np.all(np.abs(_next_torque(data, tmap(data), up.u_ff, ref.dt)) <= lim)


def _coupled(seed=0, N=30, n=2, dt=0.02):
    rng = np.random.default_rng(seed)
    m = 2 * n
    A = np.eye(m) + dt * rng.normal(size=(N, m, m)) * 0.5
    A[:, :n, n:] += dt * np.eye(n)  # positions integrate velocities
    B = np.zeros((N, m, n))
    B[:, n:, :] = dt * (np.eye(n) + 0.1 * rng.normal(size=(N, n, n)))
    M = rng.normal(size=(N, n, n))
    Am = M @ np.swapaxes(M, 1, 2) + np.eye(n)
    c = rng.normal(size=(N, n))
    a = rng.normal(size=(N, n))
    e = rng.normal(size=(N, n)) * 3
    limit = np.abs(np.einsum("kij,kj->ki", Am, a) + c).max(axis=0) * 1.05
    return PDFeedback(np.full(n, 4.0), np.full(n, 2.0)), (A, B), TorqueMap(Am, c, limit), a, e


def test_the_coupled_step_is_checked_on_its_own_model():
    fb, (A, B), tmap, a, e = _coupled()
    N, n = e.shape
    early = {"max_iter": 5, "polishing": False, "eps_abs": 0.1, "eps_rel": 0.1}
    qp = LiftedQP(fb, 0.02, N, q=1.0, r=1e-3, coupled=True, **early)
    du, info = qp.solve(e, a, tmap, 0.99, state=(A, B))
    # the dense lifted LTV model x = G du, written out here: x[k] = sum_i Phi(k, i+1) B_i du_i
    m = 2 * n
    G = np.zeros((N, m, N, n))
    for i in range(N - 1):
        blk = B[i]
        for k in range(i + 1, N):
            G[k, :, i, :] = blk
            blk = A[k] @ blk
    x = np.einsum("kaib,ib->ka", G, du)
    dq, dv = x[:, :n], x[:, n:]
    tau = tmap.torque(a + du - fb.kp * dq - fb.kv * dv)
    assert info["retried"] and "solved" in info["status"]
    assert info["limit_excess"].max() > 0.1  # the solver's step was over, after the retry too
    assert (np.abs(tau) > tmap.limit).sum() == 0
    assert np.all(np.abs(tau) <= 0.99 * tmap.limit + 1e-9)


def test_solver_settings_are_checked():
    with pytest.raises(ExoIlcInputError, match="unknown OSQP setting 'polish'"):
        ConstrainedNormOptimal(FB, 0.01, 10, None, solver={"polish": False})
    with pytest.raises(ExoIlcInputError, match="constrained_norm_optimal margin: 1.5"):
        ConstrainedNormOptimal(FB, 0.01, 10, None, margin=1.5)
    with pytest.raises(ExoIlcInputError, match="constrained norm-optimal r: 0"):
        LiftedQP(FB, 0.01, 10, r=0)


def _tiny(seed=0, N=8):
    rng = np.random.default_rng(seed)
    fb = PDFeedback([4.0, 9.0], [2.0, 3.0])
    M = rng.normal(size=(N, 2, 2))
    A = M @ np.swapaxes(M, 1, 2) + np.eye(2)  # SPD per sample
    c = rng.normal(size=(N, 2))
    a = rng.normal(size=(N, 2)) * 2
    e = rng.normal(size=(N, 2))
    limit = np.abs(np.einsum("kij,kj->ki", A, a) + c).max(axis=0) * 0.6  # some rows active
    return fb, TorqueMap(A, c, limit), a, e


def test_qp_step_satisfies_kkt_and_matches_a_dense_solution():
    fb, tmap, a, e = _tiny()
    N, dt = 8, 0.05
    qp = LiftedQP(fb, dt, N, q=1.0, r=0.1, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000)
    du, info = qp.solve(e, a, tmap, margin=1.0)
    P, p, Acon, lo, hi, _ = qp.matrices(e, a, tmap, 1.0)
    x, y = info["x"], info["y"]
    Ax = Acon @ x
    tol = 1e-6
    # stationarity: P x + p + A^T y = 0
    assert np.linalg.norm(P @ x + p + Acon.T @ y) <= tol * (1 + np.linalg.norm(p))
    # primal feasibility
    assert np.all(Ax >= lo - tol) and np.all(Ax <= hi + tol)
    # dual feasibility + complementary slackness (OSQP: y > 0 at the upper bound, < 0 lower)
    ineq = slice(qp.n_eq, None)
    yi, Axi, loi, hii = y[ineq], Ax[ineq], lo[ineq], hi[ineq]
    assert np.all(np.abs(yi[yi > tol] * (Axi[yi > tol] - hii[yi > tol])) <= tol)
    assert np.all(np.abs(yi[yi < -tol] * (Axi[yi < -tol] - loi[yi < -tol])) <= tol)
    assert np.all(np.abs(yi[(Axi < hii - 1e-4) & (Axi > loi + 1e-4)]) <= tol)
    assert np.any(np.abs(yi) > 1e-3)  # some torque limit is active: a real test

    # Independent: the dense lifted model (Toeplitz P_q, P_v) and SLSQP.
    models = lifted_closed_loop(dt, fb.kp, fb.kv, N)
    Pq = [m.dense() for m in models]
    from scipy.linalg import toeplitz

    Pv = [toeplitz(m.h_v, np.zeros(N)) for m in models]

    def unpack(z):
        return z.reshape(2, N).T

    def cost(z):
        d = unpack(z)
        eq = np.stack([e[:, j] - Pq[j] @ d[:, j] for j in range(2)], axis=1)
        return float((eq**2).sum() + 0.1 * (d**2).sum())

    def torque(z):
        d = unpack(z)
        da = np.stack(
            [d[:, j] - fb.kp[j] * Pq[j] @ d[:, j] - fb.kv[j] * Pv[j] @ d[:, j] for j in range(2)],
            axis=1,
        )
        return tmap.torque(a + da)

    cons = [
        {"type": "ineq", "fun": lambda z: (tmap.limit - torque(z)).ravel()},
        {"type": "ineq", "fun": lambda z: (tmap.limit + torque(z)).ravel()},
    ]
    ref = minimize(
        cost,
        np.zeros(2 * N),
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 1000},
    )
    assert ref.success
    np.testing.assert_allclose(du, unpack(ref.x), atol=1e-5)
    np.testing.assert_allclose(info["predicted_error"][:, 0], e[:, 0] - Pq[0] @ du[:, 0], atol=1e-7)


def test_a_correction_that_runs_away_falls_back_to_the_scaled_step(clipped_trial, monkeypatch):
    """When correcting sample by sample makes the step's states grow without bound (limits
    falling below the last trial's torques did that, from trial 39 of fatigue), the solver's
    step is scaled back until its predicted torque is within the limits instead."""
    arm, ref, lim, data = clipped_trial
    tmap = ComputedTorqueMap(arm, 0.5 * lim)(data)
    law = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, None)
    qp, N, n = law.qp, ref.t.size, 3
    a = data.u
    du = np.full((N, n), 40.0)  # a large step: over the limits
    predicted = qp.predicted_torque(du, a, tmap)
    stable = qp.state_matrices(None)
    unstable = (np.broadcast_to(3.0 * np.eye(2 * n), stable[0].shape), stable[1])
    monkeypatch.setattr(qp, "state_matrices", lambda state=None: unstable)
    out, info = qp.enforce_limits(du, a, tmap, predicted=predicted)
    assert np.all(np.isfinite(out)) and 0.0 <= info["step_scale"] < 1.0
    np.testing.assert_allclose(out, info["step_scale"] * du)
    monkeypatch.undo()
    tau = qp.predicted_torque(out, a, tmap)[0]
    base = tmap.torque(a)
    fixable = np.abs(base) <= 0.5 * lim
    assert np.all(np.abs(tau)[fixable] <= np.broadcast_to(0.5 * lim, tau.shape)[fixable] + 1e-9)


def test_a_step_whose_predicted_torque_is_not_finite_is_checked_not_crashed(clipped_trial):
    """A NaN in the predicted torque counts as over the limits (the check's non-finite
    branch): the step is checked from that sample on and comes back finite and feasible,
    where dropping the branch leaves no sample to start from (an IndexError)."""
    arm, ref, lim, data = clipped_trial
    lim = 3.0 * lim  # room: the trial's own torque is well inside
    tmap = ComputedTorqueMap(arm, lim)(data)
    law = ConstrainedNormOptimal(FB, ref.dt, ref.t.size, None)
    qp, N, n = law.qp, ref.t.size, 3
    a = data.u
    du = np.zeros((N, n))
    tau, x = qp.predicted_torque(du, a, tmap)
    tau = tau.copy()
    assert np.all(np.abs(tau) <= 0.9 * lim)  # a sample well within the limits, made non-finite
    tau[N // 2, 1] = np.nan
    out, info = qp.enforce_limits(du, a, tmap, predicted=(tau, x))
    assert np.all(np.isfinite(out))
    assert info["limit_excess"][1] == np.inf and info["limit_excess"][0] == 0.0
    real = qp.predicted_torque(out, a, tmap)[0]
    assert np.all(np.abs(real[N // 2 :]) <= lim * (1 + 1e-9))
