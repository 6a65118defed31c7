"""The compiled LTV recursions give the numpy loops' results bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.control.ltv import LTVLifted


def _states(A, B, du):
    x, xk = np.zeros((A.shape[0], A.shape[1])), np.zeros(A.shape[1])
    for k in range(A.shape[0] - 1):
        xk = A[k] @ xk + B[k] @ du[k]
        x[k + 1] = xk
    return x


def _adjoint(A, B, C, e):
    N, Ct = A.shape[0], C.T
    out, mu = np.zeros((N, B.shape[2])), np.zeros(A.shape[1])
    for k in range(N - 1, 0, -1):
        mu = Ct @ e[k] + A[k].T @ mu if k < N - 1 else Ct @ e[k]
        out[k - 1] = B[k - 1].T @ mu
    return out


def _riccati(A, B, C, e, q, r):
    N, m, n = A.shape[0], A.shape[1], B.shape[2]
    qCtC = q * (C.T @ C)
    Ks, Gs, svec = np.zeros((N, n, m)), np.zeros((N, n, m)), np.zeros((N + 1, m))
    S, s = np.zeros((m, m)), np.zeros(m)
    for k in range(N - 1, -1, -1):
        if k < N - 1:
            Ak, Bk = A[k], B[k]
            G = np.linalg.solve(r * np.eye(n) + Bk.T @ (S @ Bk), Bk.T)
            Kk = G @ (S @ Ak)
            Ks[k], Gs[k] = Kk, G
            AmBK = Ak - Bk @ Kk
            S_new, s_new = qCtC + Ak.T @ S @ AmBK, q * (C.T @ e[k]) + AmBK.T @ s
        else:
            S_new, s_new = qCtC, q * (C.T @ e[k])
        svec[k + 1] = s
        S, s = 0.5 * (S_new + S_new.T), s_new
    du, x = np.zeros((N, n)), np.zeros(m)
    for k in range(N - 1):
        du[k] = -Ks[k] @ x + Gs[k] @ svec[k + 1]
        x = A[k] @ x + B[k] @ du[k]
    return du


def _case(N, n, p):
    rng = np.random.default_rng(N)
    m = 2 * n
    A = np.eye(m) + 1e-2 * rng.normal(size=(N, m, m))
    B = 1e-2 * rng.normal(size=(N, m, n))
    C = np.hstack([np.eye(n), np.zeros((n, n))]) if p == n else rng.normal(size=(p, m))
    return A, B, C, rng.normal(size=(N, n)), rng.normal(size=(N, p))


@pytest.mark.parametrize(("N", "n", "p"), [(1201, 3, 3), (300, 2, 3), (200, 4, 4)])
def test_the_compiled_recursions_are_the_numpy_loops_bit_for_bit(N, n, p):
    A, B, C, du, e = _case(N, n, p)
    model = LTVLifted(A, B, C)
    assert np.array_equal(model.P(du), _states(A, B, du) @ C.T)
    assert np.array_equal(model.PT(e), _adjoint(A, B, C, e))
    assert np.array_equal(model.norm_optimal_step(e, 2.0, 1e-3), _riccati(A, B, C, e, 2.0, 1e-3))


@pytest.mark.parametrize(("N", "n"), [(50, 1), (200, 7)])
def test_the_compiled_step_is_the_numpy_loops_to_rounding_where_blas_differs(N, n):
    # one joint and seven: numpy's and numba's BLAS take other kernels for some products
    A, B, C, du, e = _case(N, n, n)
    model = LTVLifted(A, B, C)
    assert np.array_equal(model.P(du), _states(A, B, du) @ C.T)
    assert np.array_equal(model.PT(e), _adjoint(A, B, C, e))
    ref = _riccati(A, B, C, e, 2.0, 1e-3)
    assert np.abs(model.norm_optimal_step(e, 2.0, 1e-3) - ref).max() <= 1e-12 * np.abs(ref).max()
