"""LTV lifted model: recursions against the dense lifted matrix, and the linearized closed loop
against finite differences of the real nonlinear plant."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.arm import paper_arm
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.ltv import DecoupledLTI, LTVLifted
from exo_ilc.disturbance import PAPER_DISTURBANCE
from exo_ilc.dynamics.linearize import closed_loop_jacobians
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.nonlinear import NonlinearPlant

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])


def _random_ltv(N=12, m=6, n=3, p=3, seed=1):
    rng = np.random.default_rng(seed)
    A = np.eye(m) + 0.1 * rng.normal(size=(N, m, m))
    B = rng.normal(size=(N, m, n))
    C = rng.normal(size=(p, m))
    return LTVLifted(A, B, C), rng


def _dense_by_impulses(model):
    """P column by column from the forward recursion (independent of ``dense``)."""
    N, n = model.N, model.n
    cols = []
    for j in range(N * n):
        e = np.zeros(N * n)
        e[j] = 1.0
        cols.append(model.P(e.reshape(N, n)).ravel())
    return np.column_stack(cols)


def test_recursions_equal_the_dense_lifted_matrix():
    model, rng = _random_ltv()
    P = model.dense()
    np.testing.assert_allclose(P, _dense_by_impulses(model), atol=1e-12)
    assert np.all(P[:3] == 0)  # strictly causal: y_0 does not depend on the input
    du = rng.normal(size=(model.N, 3))
    e = rng.normal(size=(model.N, 3))
    np.testing.assert_allclose(model.P(du).ravel(), P @ du.ravel(), atol=1e-10)
    np.testing.assert_allclose(model.PT(e).ravel(), P.T @ e.ravel(), atol=1e-10)


@pytest.mark.parametrize("q, r", [(1.0, 1e-3), (2.0, 0.3), (1.0, 1e-8)])
def test_riccati_step_equals_the_dense_norm_optimal_solution(q, r):
    model, rng = _random_ltv()
    P = model.dense()
    e = rng.normal(size=(model.N, 3))
    dense = np.linalg.solve(q * P.T @ P + r * np.eye(P.shape[1]), q * P.T @ e.ravel())
    np.testing.assert_allclose(model.norm_optimal_step(e, q, r).ravel(), dense, atol=1e-10)


def test_shifted_inverse_reproduces_the_error():
    model, rng = _random_ltv()
    e = rng.normal(size=(model.N, 3))
    du = model.solve_shifted(e)
    np.testing.assert_allclose((model.dense() @ du.ravel()).reshape(-1, 3)[1:], e[1:], atol=1e-9)
    assert np.all(du[-1] == 0)


def test_gain_peak_estimates_the_largest_singular_value():
    model, _ = _random_ltv()
    smax = np.linalg.svd(model.dense(), compute_uv=False)[0]
    assert model.gain_peak(iterations=200) == pytest.approx(smax, rel=1e-6)


def test_decoupled_lti_behind_the_same_interface():
    N = 40
    joints = lifted_closed_loop(1e-3, FB.kp, FB.kv, N)
    model = DecoupledLTI(joints)
    rng = np.random.default_rng(3)
    e = rng.normal(size=(N, 3))
    for j, m in enumerate(joints):
        P = m.dense()
        ref = np.linalg.solve(P.T @ P + 1e-9 * np.eye(N), P.T @ e[:, j])
        np.testing.assert_allclose(
            model.norm_optimal_step(e, 1.0, 1e-9)[:, j], ref, rtol=1e-8, atol=1e-8
        )
        np.testing.assert_allclose(model.PT(e)[:, j], P.T @ e[:, j], atol=1e-14)


def test_bad_shapes_are_refused():
    with pytest.raises(ExoIlcInputError, match="LTV B"):
        LTVLifted(np.zeros((4, 2, 2)), np.zeros((3, 2, 1)), np.zeros((1, 2)))
    model, _ = _random_ltv()
    with pytest.raises(ExoIlcInputError, match="must have shape"):
        model.P(np.zeros((3, 3)))


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ltv_arms")
    params = paper_arm()
    nominal = ArmModel.from_parameters(params, folder / "nominal")
    patient = ArmModel.from_parameters(
        params.scaled(mass_factor=1.2, length_factor=0.9, com_shift=0.1), folder / "patient"
    )
    return nominal, patient


def test_linearization_predicts_the_real_plant_to_first_order(arms):
    """A small feedforward change's effect on the next trial (nonlinear plant, mismatched
    patient, eta) matches the LTV prediction with an error that shrinks like eps."""
    nominal, patient = arms
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], duration=0.5)
    plant = NonlinearPlant(patient, nominal, PAPER_DISTURBANCE)
    u0 = 0.5 * ref.qdd
    base = plant.run_trial(u0, ref, FB).data
    A, B = closed_loop_jacobians(
        patient.model,
        nominal.model,
        ref.dt,
        base.q,
        base.qd,
        base.u,
        FB.kp,
        FB.kv,
        PAPER_DISTURBANCE(ref.t),
    )
    model = LTVLifted(A, B, np.hstack([np.eye(3), np.zeros((3, 3))]))
    direction = np.sin(2 * np.pi * ref.t[:, None] * np.array([1.0, 2.0, 3.0])) * [5, 5, 20]
    predicted = model.P(direction)
    errors = []
    for eps in (1e-2, 1e-3):
        moved = plant.run_trial(u0 + eps * direction, ref, FB).data
        fd = (moved.q - base.q) / eps
        errors.append(np.abs(fd - predicted).max() / np.abs(predicted).max())
    assert errors[1] < 1e-4
    assert errors[0] / errors[1] == pytest.approx(10.0, rel=0.2)  # first order: O(eps)


def test_control_modules_never_import_pinocchio_dynamics_or_the_simulator():
    import ast
    from pathlib import Path

    import exo_ilc.control.ltv as ltv
    import exo_ilc.control.model_based as model_based
    import exo_ilc.control.newton as newton

    for mod in (ltv, newton, model_based):
        names = set()
        for node in ast.walk(ast.parse(Path(mod.__file__).read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names.add(node.module or "")
        assert not any(
            n.startswith(("pinocchio", "exo_ilc.sim", "exo_ilc.dynamics")) for n in names
        ), mod.__name__
