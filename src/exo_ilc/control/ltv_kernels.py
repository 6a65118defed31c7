"""Compiled (numba) recursions of :class:`~exo_ilc.control.ltv.LTVLifted`.

The recursions run sample by sample over a trial (``x_{k+1} = A_k x_k + B_k du_k`` forward,
its adjoint backward, the Riccati sweep of the norm-optimal step); as Python loops over 6x6
matrices they cost 5-10 us a sample, compiled well under one. Each is written with the same
matrix products and solves, in the same order, as the numpy loop it replaces: numba calls
BLAS (``gemv``, ``gemm``) and LAPACK (``gesv``) for them as numpy does, so the results are
those of the loop bit for bit on arms of two to four joints (the paper's three); on one
joint and on seven numba's BLAS takes other kernels for some products of the Riccati sweep
and its step agrees to rounding (``tests/test_ltv_kernels.py`` keeps the loops as the
reference). Compiled at the first call and cached on disk (``cache=True``, beside this
file as for :mod:`exo_ilc.dynamics.compiled`); this module is imported only when a
recursion runs, so importing the control layer loads no numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["states", "adjoint", "riccati_step"]


@njit(cache=True)
def states(A, B, du):  # pragma: no cover - compiled
    """State deviations ``x`` (N, m) from ``x_0 = 0``: ``x_{k+1} = A_k x_k + B_k du_k``.

    Parameters
    ----------
    A : (N, m, m) array
    B : (N, m, n) array
    du : (N, n) array

    Returns
    -------
    (N, m) array
    """
    N, m = A.shape[0], A.shape[1]
    x = np.zeros((N, m))
    xk = np.zeros(m)
    for k in range(N - 1):
        xk = A[k] @ xk + B[k] @ du[k]
        x[k + 1] = xk
    return x


@njit(cache=True)
def adjoint(A, B, Ct, e):  # pragma: no cover - compiled
    """``P^T e``: ``mu_k = C^T e_k + A_k^T mu_(k+1)`` backwards, ``out_(k-1) = B_(k-1)^T mu_k``.

    Parameters
    ----------
    A : (N, m, m) array
    B : (N, m, n) array
    Ct : (m, p) array
        C transposed.
    e : (N, p) array

    Returns
    -------
    (N, n) array
    """
    N, m = A.shape[0], A.shape[1]
    out = np.zeros((N, B.shape[2]))
    mu = np.zeros(m)
    for k in range(N - 1, 0, -1):
        mu = Ct @ e[k] + A[k].T @ mu if k < N - 1 else Ct @ e[k]
        out[k - 1] = B[k - 1].T @ mu
    return out


@njit(cache=True)
def riccati_step(A, B, C, e, q, r):  # pragma: no cover - compiled
    """``argmin q sum |e_k - C x_k|^2 + r sum |du_k|^2`` by the Riccati sweep, then forward.

    Parameters
    ----------
    A : (N, m, m) array
    B : (N, m, n) array
    C : (p, m) array
    e : (N, p) array
    q, r : float
        Positive weights.

    Returns
    -------
    (N, n) array
        du (see :meth:`exo_ilc.control.ltv.LTVLifted.norm_optimal_step`).
    """
    N, m, n = A.shape[0], A.shape[1], B.shape[2]
    qCtC = q * (C.T @ C)
    Ct = C.T
    Ks = np.zeros((N, n, m))
    Gs = np.zeros((N, n, m))  # H^-1 B^T
    svec = np.zeros((N + 1, m))
    S = np.zeros((m, m))
    s = np.zeros(m)
    rI = r * np.eye(n)
    for k in range(N - 1, -1, -1):
        # V_{k+1} = (S, s); stage k: choose du_k, pay q|e_k - C x_k|^2.
        if k < N - 1:
            Ak, Bk = A[k], B[k]
            SB = S @ Bk
            H = rI + Bk.T @ SB
            G = np.linalg.solve(H, np.ascontiguousarray(Bk.T))
            Kk = G @ (S @ Ak)
            Ks[k], Gs[k] = Kk, G
            AmBK = Ak - Bk @ Kk
            S_new = qCtC + (Ak.T @ S) @ AmBK
            s_new = q * (Ct @ e[k]) + AmBK.T @ s
        else:
            S_new = qCtC
            s_new = q * (Ct @ e[k])
        svec[k + 1] = s
        S = 0.5 * (S_new + S_new.T)
        s = s_new
    du = np.zeros((N, n))
    x = np.zeros(m)
    for k in range(N - 1):
        du[k] = -Ks[k] @ x + Gs[k] @ svec[k + 1]
        x = A[k] @ x + B[k] @ du[k]
    return du
