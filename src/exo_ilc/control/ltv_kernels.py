"""Compiled (numba) recursions of :class:`~exo_ilc.control.ltv.LTVLifted`.

The recursions run sample by sample over a trial (``x_{k+1} = A_k x_k + B_k du_k`` forward,
its adjoint backward, the Riccati sweep of the norm-optimal step); as Python loops over 6x6
matrices they cost 5-10 us a sample, here well under one. Plain loops, no fast-math: the
same inputs give the same bits in every process. Compiled at the first call and cached on
disk (``cache=True``, beside this file as for :mod:`exo_ilc.dynamics.compiled`); this module
is imported only when a recursion runs, so importing the control layer loads no numba.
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
    n = B.shape[2]
    x = np.zeros((N, m))
    for k in range(N - 1):
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += A[k, i, j] * x[k, j]
            t = 0.0
            for j in range(n):
                t += B[k, i, j] * du[k, j]
            x[k + 1, i] = s + t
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
    n, p = B.shape[2], Ct.shape[1]
    out = np.zeros((N, n))
    mu = np.zeros(m)
    new = np.zeros(m)
    for k in range(N - 1, 0, -1):
        for i in range(m):
            s = 0.0
            for j in range(p):
                s += Ct[i, j] * e[k, j]
            if k < N - 1:
                t = 0.0
                for j in range(m):
                    t += A[k, j, i] * mu[j]
                s += t
            new[i] = s
        mu[:] = new
        for i in range(n):
            s = 0.0
            for j in range(m):
                s += B[k - 1, j, i] * mu[j]
            out[k - 1, i] = s
    return out


@njit(cache=True)
def _cholesky_solve(H, R, out):  # pragma: no cover - compiled
    """``out = H^-1 R`` for symmetric positive definite H (n, n), R (n, m); H is overwritten."""
    n = H.shape[0]
    for j in range(n):
        d = H[j, j]
        for k in range(j):
            d -= H[j, k] * H[j, k]
        d = np.sqrt(d)
        H[j, j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s -= H[i, k] * H[j, k]
            H[i, j] = s / d
    for c in range(R.shape[1]):
        for i in range(n):
            s = R[i, c]
            for k in range(i):
                s -= H[i, k] * out[k, c]
            out[i, c] = s / H[i, i]
        for i in range(n - 1, -1, -1):
            s = out[i, c]
            for k in range(i + 1, n):
                s -= H[k, i] * out[k, c]
            out[i, c] = s / H[i, i]


@njit(cache=True)
def _matmul(X, Y, out):  # pragma: no cover - compiled
    for i in range(X.shape[0]):
        for j in range(Y.shape[1]):
            s = 0.0
            for k in range(X.shape[1]):
                s += X[i, k] * Y[k, j]
            out[i, j] = s


@njit(cache=True)
def _riccati_stage(k, A, B, S, qCtC, rI, G, K, SA, SB, AmBK, S_new):  # pragma: no cover
    """One backward Riccati stage: G, K of sample k and the new S (symmetrised, in place)."""
    m, n = A.shape[1], B.shape[2]
    Ak, Bk = A[k], B[k]
    _matmul(S, Bk, SB)
    H = rI.copy()
    for i in range(n):
        for j in range(n):
            s = 0.0
            for c in range(m):
                s += Bk[c, i] * SB[c, j]
            H[i, j] += s
    _cholesky_solve(H, Bk.T.copy(), G)
    _matmul(S, Ak, SA)
    _matmul(G, SA, K)
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += Bk[i, c] * K[c, j]
            AmBK[i, j] = Ak[i, j] - s
    _matmul(S, AmBK, SA)  # S (A - B K), reusing SA
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(m):
                s += Ak[c, i] * SA[c, j]
            S_new[i, j] = qCtC[i, j] + s
    for i in range(m):
        for j in range(m):
            S[i, j] = 0.5 * (S_new[i, j] + S_new[j, i])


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
    N, m = A.shape[0], A.shape[1]
    n, p = B.shape[2], C.shape[0]
    qCtC = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(p):
                s += C[c, i] * C[c, j]
            qCtC[i, j] = q * s
    rI = r * np.eye(n)
    Ks = np.zeros((N, n, m))
    Gs = np.zeros((N, n, m))
    svec = np.zeros((N + 1, m))
    S = qCtC.copy()
    s_cur = np.zeros(m)
    for i in range(m):
        t = 0.0
        for c in range(p):
            t += C[c, i] * e[N - 1, c]
        s_cur[i] = q * t
    SA, SB = np.zeros((m, m)), np.zeros((m, n))
    AmBK, S_new = np.zeros((m, m)), np.zeros((m, m))
    s_new = np.zeros(m)
    for k in range(N - 2, -1, -1):
        svec[k + 1] = s_cur
        _riccati_stage(k, A, B, S, qCtC, rI, Gs[k], Ks[k], SA, SB, AmBK, S_new)
        for i in range(m):
            t = 0.0
            for c in range(p):
                t += C[c, i] * e[k, c]
            u = 0.0
            for c in range(m):
                u += AmBK[c, i] * s_cur[c]
            s_new[i] = q * t + u
        s_cur[:] = s_new
    du = np.zeros((N, n))
    x = np.zeros(m)
    nxt = np.zeros(m)
    for k in range(N - 1):
        for i in range(n):
            t = 0.0
            for c in range(m):
                t += -Ks[k, i, c] * x[c] + Gs[k, i, c] * svec[k + 1, c]
            du[k, i] = t
        for i in range(m):
            t = 0.0
            for c in range(m):
                t += A[k, i, c] * x[c]
            for c in range(n):
                t += B[k, i, c] * du[k, c]
            nxt[i] = t
        x[:] = nxt
    return du
