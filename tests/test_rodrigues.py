"""The hand-written Rodrigues model against Pinocchio and against finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from exo_ilc.dynamics.rodrigues import RodriguesModel
from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError
from tests.support.robots import ROBOTS, RPR_URDF, erd_robots


@pytest.fixture(scope="module")
def rpr_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("rpr") / "rpr.urdf"
    p.write_text(RPR_URDF)
    return p


ALL = [*ROBOTS, "rpr"]


def _path(name, rpr_path):
    return rpr_path if name == "rpr" else ROBOTS[name]


def _models(name, rpr_path):
    path = _path(name, rpr_path)
    model = pin.buildModelFromUrdf(str(path))
    return model, model.createData(), RodriguesModel.from_urdf(path)


def _states(model, count, seed):
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    q = rng.uniform(lo, hi, (count, model.nq))
    return q, rng.normal(size=(count, model.nv)) * 2, rng.normal(size=(count, model.nv)) * 5


def _close(actual, expected, rel=1e-9):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale)


@pytest.mark.parametrize("name", ALL)
def test_dynamics_agree_with_pinocchio(name, rpr_path):
    model, data, rod = _models(name, rpr_path)
    assert rod.nq == model.nq
    assert rod.joint_names == tuple(model.names[1:])
    qs, vs, accs = _states(model, 200, seed=1)
    A, c, g, tau = rod.mass_matrix(qs), rod.coriolis(qs, vs), rod.gravity(qs), None
    tau = rod.inverse_dynamics(qs, vs, accs)
    for k, (q, v, a) in enumerate(zip(qs, vs, accs, strict=True)):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        grav = pin.computeGeneralizedGravity(model, data, q)
        _close(A[k], M)
        _close(g[k], grav)
        _close(c[k], pin.rnea(model, data, q, v, np.zeros(model.nv)) - grav)
        _close(c[k], pin.computeCoriolisMatrix(model, data, q, v) @ v)
        _close(tau[k], pin.rnea(model, data, q, v, a))
        # Mass centres against Pinocchio's placements.
        pin.forwardKinematics(model, data, q)
        r = rod.com_positions(q)
        for i in range(model.nv):
            _close(r[i], data.oMi[i + 1].act(model.inertias[i + 1].lever))


@pytest.mark.parametrize("name", ALL)
def test_mass_matrix_is_symmetric_positive_definite(name, rpr_path):
    model, _, rod = _models(name, rpr_path)
    A = rod.mass_matrix(_states(model, 100, seed=2)[0])
    assert np.array_equal(A, np.swapaxes(A, 1, 2)) or np.allclose(A, np.swapaxes(A, 1, 2))
    assert np.all(np.linalg.eigvalsh(A) > 0)


@pytest.mark.parametrize("name", ALL)
def test_quasi_base_vectors_are_com_jacobians(name, rpr_path):
    model, _, rod = _models(name, rpr_path)
    h = 1e-6
    for q in _states(model, 10, seed=3)[0]:
        T, _ = rod.quasi_base_vectors(q)
        for a in range(rod.nq):
            dq = np.zeros(rod.nq)
            dq[a] = h
            fd = (rod.com_positions(q + dq) - rod.com_positions(q - dq)) / (2 * h)
            np.testing.assert_allclose(T[:, a], fd, atol=1e-8)
            # T_a(i) = 0 for a > i.
            assert np.all(T[:a, a] == 0)


@pytest.mark.parametrize("name", ALL)
def test_metric_derivative_matches_finite_differences(name, rpr_path):
    model, _, rod = _models(name, rpr_path)
    h = 1e-6
    for q in _states(model, 10, seed=4)[0]:
        dA = rod.mass_matrix_derivative(q)
        for c in range(rod.nq):
            dq = np.zeros(rod.nq)
            dq[c] = h
            fd = (rod.mass_matrix(q + dq) - rod.mass_matrix(q - dq)) / (2 * h)
            np.testing.assert_allclose(dA[:, :, c], fd, atol=1e-8 * max(1, np.abs(fd).max()))


@pytest.mark.parametrize("name", ALL)
def test_christoffel_structure_and_energy_identity(name, rpr_path):
    """Gamma is symmetric in (a, b), and c = dA/dt qd - 1/2 d(qd' A qd)/dq (Lagrange)."""
    model, _, rod = _models(name, rpr_path)
    qs, vs, _ = _states(model, 20, seed=5)
    G = rod.christoffel(qs)
    np.testing.assert_allclose(G, np.swapaxes(G, 1, 2), atol=1e-12)
    dA = rod.mass_matrix_derivative(qs)
    adot = np.einsum("zabc,zc->zab", dA, vs)
    lagrange = np.einsum("zab,zb->za", adot, vs) - 0.5 * np.einsum("zabc,za,zb->zc", dA, vs, vs)
    np.testing.assert_allclose(rod.coriolis(qs, vs), lagrange, atol=1e-10)
    # dA/dt - 2 C is skew-symmetric with C_ga = sum_b Gamma_ab,g qd_b.
    C = np.einsum("zabg,zb->zga", G, vs)
    N = adot - 2 * C
    np.testing.assert_allclose(N, -np.swapaxes(N, 1, 2), atol=1e-10)


@pytest.mark.parametrize("name", ALL)
def test_forward_dynamics_inverts_inverse_dynamics(name, rpr_path):
    model, data, rod = _models(name, rpr_path)
    qs, vs, accs = _states(model, 50, seed=6)
    tau = rod.inverse_dynamics(qs, vs, accs)
    np.testing.assert_allclose(rod.forward_dynamics(qs, vs, tau), accs, atol=1e-8)
    for q, v, t in zip(qs[:5], vs[:5], tau[:5], strict=True):
        _close(rod.forward_dynamics(q, v, t), pin.aba(model, data, q, v, t), rel=1e-8)


@pytest.mark.parametrize("name", ALL)
def test_batched_equals_single(name, rpr_path):
    model, _, rod = _models(name, rpr_path)
    qs, vs, accs = _states(model, 16, seed=7)
    batched = [
        rod.mass_matrix(qs),
        rod.coriolis(qs, vs),
        rod.gravity(qs),
        rod.inverse_dynamics(qs, vs, accs),
        rod.christoffel(qs),
    ]
    for k in range(len(qs)):
        single = [
            rod.mass_matrix(qs[k]),
            rod.coriolis(qs[k], vs[k]),
            rod.gravity(qs[k]),
            rod.inverse_dynamics(qs[k], vs[k], accs[k]),
            rod.christoffel(qs[k]),
        ]
        for b, s in zip(batched, single, strict=True):
            assert b[k].shape == s.shape
            np.testing.assert_allclose(b[k], s, rtol=1e-14, atol=1e-15)


_ARM = RodriguesModel.from_urdf(ROBOTS["exo_arm"])
_PIN = pin.buildModelFromUrdf(str(ROBOTS["exo_arm"]))
_PIN_DATA = _PIN.createData()
finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    q=arrays(float, 3, elements=st.floats(-np.pi, np.pi)),
    v=arrays(float, 3, elements=finite),
    a=arrays(float, 3, elements=finite),
)
def test_paper_arm_inverse_dynamics_property(q, v, a):
    _close(_ARM.inverse_dynamics(q, v, a), pin.rnea(_PIN, _PIN_DATA, q, v, a))


def test_refuses_branching_tree():
    with pytest.raises(UnsupportedChainError, match="branches at link .*panda"):
        RodriguesModel.from_urdf(erd_robots() / "panda_description/urdf/panda.urdf")


@pytest.mark.parametrize(
    "path",
    [
        "kinova_description/robots/kinova.urdf",
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    ],
)
def test_refuses_continuous_joints(path):
    with pytest.raises(UnsupportedChainError, match="joint '.*' is continuous"):
        RodriguesModel.from_urdf(erd_robots() / path)


def test_refuses_floating_base(tmp_path):
    text = RPR_URDF.replace('name="j1" type="revolute"', 'name="j1" type="floating"')
    p = tmp_path / "floating.urdf"
    p.write_text(text)
    with pytest.raises(UnsupportedChainError, match="joint 'j1' is floating"):
        RodriguesModel.from_urdf(p)


@pytest.mark.parametrize(
    "args,match",
    [
        ((np.zeros(2),), r"q must have shape \(3,\)"),
        ((np.zeros((4, 2)),), r"q must have shape"),
        ((np.array([0.0, np.nan, 0.0]),), "NaN or Inf"),
        ((np.array([0.0, np.inf, 0.0]),), "NaN or Inf"),
        ((["a", "b", "c"],), "numeric"),
    ],
)
def test_bad_state_input(args, match):
    with pytest.raises(ExoIlcInputError, match=match):
        _ARM.mass_matrix(*args)


def test_mismatched_batches():
    with pytest.raises(ExoIlcInputError, match="batch size"):
        _ARM.coriolis(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ExoIlcInputError, match="single states"):
        _ARM.coriolis(np.zeros(3), np.zeros((1, 3)))


@pytest.mark.parametrize("name", ALL)
def test_velocity_form_coriolis_is_the_christoffel_contraction(name, rpr_path):
    """coriolis() uses a velocity-contracted closed form; it must equal sum Gamma qd qd."""
    model, _, rod = _models(name, rpr_path)
    qs, vs, _ = _states(model, 30, seed=8)
    G = rod.christoffel(qs)
    np.testing.assert_allclose(
        rod.coriolis(qs, vs), np.einsum("zabg,za,zb->zg", G, vs, vs), rtol=0, atol=1e-12
    )
    A, c, g = rod.terms(qs, vs)
    np.testing.assert_array_equal(A, rod.mass_matrix(qs))
    np.testing.assert_array_equal(g, rod.gravity(qs))
    np.testing.assert_allclose(c, rod.coriolis(qs, vs), atol=1e-15)
