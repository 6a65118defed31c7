"""The constrained QP step, checked after the solver: a solver stopped early never hands out a
step whose predicted torque leaves the limits (checked here independently, through dense
lifted matrices and the torque map), and a feasible step is left as the solver gave it."""

import numpy as np
import pytest
from scipy.linalg import toeplitz

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.qp import LiftedQP
from exo_ilc.control.torque_limits import TorqueMap
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.plants import NonlinearPlant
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
    assert "solved" in info["status"] and info["iterations"] == EARLY["max_iter"]
    assert info["limit_excess"].max() > 0.01  # the solver's own step was over (a real test)
    tau = _next_torque(data, tmap(data), up.u_ff, ref.dt)
    assert (np.abs(tau) > lim).sum() == 0  # not one sample over a limit
    assert np.all(np.abs(tau) <= 0.995 * lim + 1e-9)  # corrected samples keep the margin
    assert up.info["projected_samples"].sum() > 0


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
    assert "solved" in info["status"] and info["limit_excess"].min() > 0.1  # it was over
    assert (np.abs(tau) > tmap.limit).sum() == 0
    assert np.all(np.abs(tau) <= 0.99 * tmap.limit + 1e-9)


def test_solver_settings_are_checked():
    with pytest.raises(ExoIlcInputError, match="unknown OSQP setting 'polish'"):
        ConstrainedNormOptimal(FB, 0.01, 10, None, solver={"polish": False})
    with pytest.raises(ExoIlcInputError, match="constrained_norm_optimal margin: 1.5"):
        ConstrainedNormOptimal(FB, 0.01, 10, None, margin=1.5)
    with pytest.raises(ExoIlcInputError, match="constrained norm-optimal r: 0"):
        LiftedQP(FB, 0.01, 10, r=0)
