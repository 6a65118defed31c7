"""The secant-corrected lifted model: it reproduces the recorded pairs, its adjoint is its
transpose, and its norm-optimal step is the dense least-squares solution."""

import numpy as np
import pytest

from exo_ilc.control.ltv import LTVLifted
from exo_ilc.control.secant import SecantLifted, secant_pairs
from exo_ilc.errors import ExoIlcInputError


def _ltv(N=40, n=2, seed=0):
    rng = np.random.default_rng(seed)
    m = 2 * n
    A = np.tile(np.eye(m), (N, 1, 1)) + 0.02 * rng.normal(size=(N, m, m))
    B = 0.05 * rng.normal(size=(N, m, n))
    return LTVLifted(A, B, np.hstack([np.eye(n), np.zeros((n, n))])), rng


def test_the_corrected_model_reproduces_the_recorded_pairs():
    P, rng = _ltv()
    U = [rng.normal(size=(P.N, P.n)) for _ in range(3)]
    D = [rng.normal(size=(P.N, P.p)) for _ in range(3)]
    S = SecantLifted(P, U, D, mu=1e-12)
    for u, d in zip(U, D, strict=True):
        np.testing.assert_allclose(S.P(u), d, atol=1e-8)
    x, y = rng.normal(size=(P.N, P.n)), rng.normal(size=(P.N, P.p))
    assert np.sum(S.P(x) * y) == pytest.approx(np.sum(x * S.PT(y)), rel=1e-10)
    # A direction orthogonal to the pairs is the model's.
    z = rng.normal(size=(P.N, P.n))
    Uf = np.stack([u.ravel() for u in U], 1)
    z = (z.ravel() - Uf @ np.linalg.lstsq(Uf, z.ravel(), rcond=None)[0]).reshape(z.shape)
    np.testing.assert_allclose(S.P(z), P.P(z), atol=1e-10)


def test_the_step_is_the_dense_norm_optimal_solution():
    P, rng = _ltv()
    U = [rng.normal(size=(P.N, P.n)) for _ in range(2)]
    S = SecantLifted(P, U, [P.P(u) * 1.5 for u in U])
    e = rng.normal(size=(P.N, P.p))
    n = P.N * P.n
    M = np.column_stack([S.P(c.reshape(P.N, P.n)).ravel() for c in np.eye(n)])
    dense = np.linalg.solve(M.T @ M + 1e-2 * np.eye(n), M.T @ e.ravel())
    np.testing.assert_allclose(S.norm_optimal_step(e, 1.0, 1e-2).ravel(), dense, atol=1e-6)


def test_pairs_come_from_consecutive_trials_and_skip_unchanged_inputs():
    u = [np.zeros((3, 1)), np.ones((3, 1)), np.ones((3, 1)), 3 * np.ones((3, 1))]
    e = [np.full((3, 1), v) for v in (4.0, 2.0, 2.0, 1.0)]
    U, D = secant_pairs(u, e, 5)
    assert len(U) == 2
    np.testing.assert_array_equal(U[1], 2 * np.ones((3, 1)))
    np.testing.assert_array_equal(D[0], 2 * np.ones((3, 1)))
    with pytest.raises(ExoIlcInputError):
        SecantLifted(_ltv()[0], [], [])
