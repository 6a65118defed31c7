"""Lifted (trial-domain) form of the linearized closed loop, and ILC convergence analysis.

Sampled over N steps, one joint of the PD-closed linearized loop of eq. (18) maps the
feedforward u (N,) to the position and velocity samples linearly::

    q = P_q u + d_q,    qd = P_v u + d_v,

with P_q, P_v lower-triangular Toeplitz matrices of the Markov parameters (impulse
responses) h_q, h_v and d the response to everything else (reference through the feedback,
eta, initial state). Both are *strictly* causal (h[0] = 0): u[k] acts on q from sample k+1.

No N x N matrix is formed on the default path: products with P and P^T are FFT convolutions
(O(N log N)), triangular solves are IIR filters, and the norm-optimal update is solved by
conjugate gradients. :meth:`LiftedJoint.dense` builds P explicitly (8 N^2 bytes: 200 MB for
N = 5001) for small checks only.

Analysis of a linear law ``u_{k+1} = Q (u_k + L e_k)`` per joint: asymptotic convergence iff
``rho(Q (I - L P)) < 1``; monotonic convergence in the 2-norm if ``||Q (I - L P)||_2 < 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = [
    "closed_loop_filters",
    "LiftedJoint",
    "lifted_closed_loop",
    "JointAnalysis",
]


@dataclass(frozen=True)
class JointAnalysis:
    """Lifted-form figures of one linear law on one joint: ``x_{k+1} = M x_k + c``.

    Attributes
    ----------
    rho : float
        Spectral radius of M for the trial's N samples (see ``method`` for how it is known).
    gap : float
        ``1 - rho``, computed without cancellation (it can be 1e-19 when rho rounds to 1).
    norm : float
        ||M||_2 for the finite trial when ``method`` says so, otherwise an upper bound of it
        valid for every N (the sup of the symbol, for Toeplitz M).
    norm_gap : float
        ``1 - norm``, without cancellation.
    norm_limit : float
        ``sup_w |m(e^jw)|``, the N -> infinity limit of ||M_N||_2: 1 means the rate of
        convergence is not uniform in N (some frequency is barely learned), not divergence.
    method : str
        How rho and norm were obtained.
    """

    rho: float
    gap: float
    norm: float
    norm_gap: float
    norm_limit: float
    method: str

    @property
    def asymptotic(self) -> bool:
        """rho(M) < 1 on the finite trial."""
        return bool(self.gap > 0)

    @property
    def monotonic(self) -> bool:
        """||M||_2 < 1 on the finite trial: the input change shrinks every trial."""
        return bool(self.norm_gap > 0)


def lfilter(b, a, x):
    """``scipy.signal.lfilter`` (imported on first use: the signal package is slow to load)."""
    from scipy.signal import lfilter as f

    return f(b, a, x)


def fftconvolve(h, x):
    """``scipy.signal.fftconvolve`` (imported on first use)."""
    from scipy.signal import fftconvolve as f

    return f(h, x)


@lru_cache(maxsize=64)
def closed_loop_filters(dt: float, kp: float, kv: float):
    """Transfer functions of one joint of eq. (18) under ZOH sampled-data PD feedback.

    With x = (q, qd): ``x+ = F x + G w``, ``F = Phi - Gamma [kp, kv]``, ``G = Gamma``, where
    ``Phi = [[1, dt], [0, 1]]`` and ``Gamma = [dt^2/2, dt]`` discretize the double integrator
    exactly, and ``w = u_ff + kp q_d + kv qd_d + eta``.

    Returns
    -------
    F : (2, 2) array
    a : (3,) array
        Denominator ``z^2 + a1 z + a2`` (characteristic polynomial of F).
    b_q, b_v : (3,) arrays
        Numerators from w to q and to qd (strictly proper: b[0] = 0).
    """
    phi = np.array([[1.0, dt], [0.0, 1.0]])
    gamma = np.array([dt * dt / 2, dt])
    F = phi - np.outer(gamma, [kp, kv])
    a = np.array([1.0, -(F[0, 0] + F[1, 1]), F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]])
    g1, g2 = gamma
    b_q = np.array([0.0, g1, F[0, 1] * g2 - F[1, 1] * g1])
    b_v = np.array([0.0, g2, F[1, 0] * g1 - F[0, 0] * g2])
    return F, a, b_q, b_v


def _causal_conv(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    x = np.ravel(x)  # LinearOperator hands in (N, 1) columns
    return fftconvolve(h, x)[: len(x)]


def _anticausal_conv(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    # (P^T x)[j] = sum_{i >= j} h[i - j] x[i]
    return _causal_conv(h, np.ravel(x)[::-1])[::-1]


@dataclass(frozen=True)
class LiftedJoint:
    """Lifted model of one joint: Markov parameters from u_ff to q and to qd.

    Attributes
    ----------
    h_q, h_v : (N,) arrays
        Impulse responses; ``P_q = toeplitz(h_q, [h_q[0], 0, ...])``.
    a, b_q : arrays
        The IIR form of the q channel (for triangular solves).
    """

    h_q: np.ndarray
    h_v: np.ndarray
    a: np.ndarray
    b_q: np.ndarray
    b_v: np.ndarray

    @property
    def N(self) -> int:
        """Samples per trial."""
        return self.h_q.size

    def P(self, u: np.ndarray) -> np.ndarray:
        """P_q u (FFT convolution).

        Parameters
        ----------
        u : (N,) or (N, k) array
            Feedforward changes (rad/s^2), samples along the first axis.
        """
        return _causal_conv(self.h_q, u)

    def PT(self, e: np.ndarray) -> np.ndarray:
        """P_q^T e.

        Parameters
        ----------
        e : (N,) or (N, k) array
            Errors (positions for P_q, velocities for P_v), samples along the first axis.
        """
        return _anticausal_conv(self.h_q, e)

    def PvT(self, e: np.ndarray) -> np.ndarray:
        """P_v^T e.

        Parameters
        ----------
        e : (N,) or (N, k) array
            Errors (positions for P_q, velocities for P_v), samples along the first axis.
        """
        return _anticausal_conv(self.h_v, e)

    def Pv(self, u: np.ndarray) -> np.ndarray:
        """P_v u.

        Parameters
        ----------
        u : (N,) or (N, k) array
            Feedforward changes (rad/s^2), samples along the first axis.
        """
        return _causal_conv(self.h_v, u)

    def dense(self) -> np.ndarray:
        """P_q as a dense (N, N) matrix: 8 N^2 bytes (200 MB for N = 5001)."""
        from scipy.linalg import toeplitz

        return toeplitz(self.h_q, np.zeros(self.N))

    def solve_shifted(self, e: np.ndarray) -> np.ndarray:
        """u with ``(P_q u)[1:] = e[1:]`` and u[-1] = 0: the inverse of the strictly causal P_q.

        Parameters
        ----------
        e : (N,) or (N, k) array
            Position errors (rad); ``e[0]`` is not used (no input reaches it).

        Notes
        -----
        Runs the inverse IIR filter ``a(z) / (b_q(z) / z)``; the ZOH sampling zero of the
        double integrator sits at z = -1, so this inverse is marginally stable and amplifies
        the Nyquist frequency: filter its output (see :class:`~exo_ilc.control.laws.QFiltered`).
        """
        u = np.zeros_like(e)
        u[:-1] = lfilter(self.a, self.b_q[1:], e[1:])
        return u

    def normal_solver(self, q: float, r: float):
        """A direct solver of ``(q P^T P + r I) x = rhs``, factorized once, O(N) per solve.

        Parameters
        ----------
        q, r : float
            Positive weights of the error and of the input change.

        Notes
        -----
        P = T_a^-1 T_b with T_a, T_b the banded lower-triangular Toeplitz matrices of the IIR
        coefficients (what ``lfilter`` computes from rest). With z = P x and w = T_a^-T z the
        normal equations become the sparse banded system
        ``r x + q T_b^T w = rhs``, ``T_a z - T_b x = 0``, ``T_a^T w - z = 0`` in (x, z, w),
        factorized by SuperLU: no dense N x N matrix.
        """
        N = self.N

        def banded(c):
            bands = [np.full(N - i, c[i]) for i in range(len(c))]
            return sp.diags(bands, [-i for i in range(len(c))])

        Ta, Tb = banded(self.a), banded(self.b_q)
        eye = sp.identity(N)
        K = sp.bmat([[r * eye, None, q * Tb.T], [-Tb, Ta, None], [None, -eye, Ta.T]], format="csc")
        lu = splu(K)

        def solve(rhs):
            full = np.zeros(3 * N)
            full[:N] = rhs
            return lu.solve(full)[:N]

        return solve

    def solve_normal(self, rhs: np.ndarray, q: float, r: float) -> np.ndarray:
        """Solve ``(q P^T P + r I) x = rhs`` once (a :meth:`normal_solver` used once).

        Parameters
        ----------
        rhs : (N,) or (N, k) array
            Right-hand side.
        q, r : float
            Positive weights of the error and of the input change.
        """
        return self.normal_solver(q, r)(rhs)

    def frequency_response(self, points: int = 8192):
        """H_q and H_v on ``points`` frequencies w in [0, pi] (rad/sample).

        Parameters
        ----------
        points : int
            Number of frequencies.

        Returns
        -------
        w : (points,) array
        z : (points,) complex array
            e^{jw}.
        Hq, Hv : (points,) complex arrays
        """
        w = np.linspace(0.0, np.pi, points)
        z = np.exp(1j * w)
        den = np.polyval(self.a, z)
        return w, z, np.polyval(self.b_q, z) / den, np.polyval(self.b_v, z) / den

    def shifted_gram_extremes(self, tol: float = 1e-10) -> tuple[float, float]:
        """Smallest and largest eigenvalue of ``P_s^T P_s``, by Lanczos (``eigsh``).

        ``P_s`` (N-1 x N-1) maps u[:-1] to q[1:]: lower-triangular Toeplitz with diagonal
        h_q[1] = dt^2/2 != 0, so invertible and ``P_s^T P_s`` positive definite for every
        finite N. The largest eigenvalue is found on the FFT operator, the smallest as the
        inverse of the largest eigenvalue of ``P_s^-1 P_s^-T`` (the exact inverse IIR
        filter, run forwards and time-reversed): no N x N matrix.

        Parameters
        ----------
        tol : float
            Relative accuracy asked of ``eigsh``.

        Returns
        -------
        (float, float)
            sigma_min(P_s)^2, sigma_max(P_s)^2.

        Notes
        -----
        For the double integrator under ZOH the sampling zero at z = -1 makes sigma_min tiny
        (about 1.5e-21 at N = 5001, dt = 1 ms); a dense SVD agrees to 8 digits.
        """
        from scipy.sparse.linalg import LinearOperator, eigsh

        n1 = self.N - 1

        def ps(x):
            return self.P(np.concatenate([np.ravel(x), [0.0]]))[1:]

        def pst(y):
            return self.PT(np.concatenate([[0.0], np.ravel(y)]))[:-1]

        def inv(e):
            return lfilter(self.a, self.b_q[1:], np.ravel(e))

        def inv_t(y):  # (P_s^-1)^T = J P_s^-1 J for a Toeplitz P_s
            return inv(np.ravel(y)[::-1])[::-1]

        gram = LinearOperator((n1, n1), matvec=lambda x: pst(ps(x)), dtype=float)
        gram_inv = LinearOperator((n1, n1), matvec=lambda x: inv(inv_t(x)), dtype=float)
        v0 = np.ones(n1)
        top = eigsh(gram, k=1, which="LA", tol=tol, v0=v0, return_eigenvectors=False)[0]
        inv_top = eigsh(gram_inv, k=1, which="LA", tol=tol, v0=v0, return_eigenvectors=False)
        return float(1.0 / inv_top[0]), float(top)

    def gain_peak(self, points: int = 8192) -> float:
        """sup_w |H_q(e^jw)|: the N -> infinity limit of sigma_max(P_q), an upper bound.

        Parameters
        ----------
        points : int
            Number of frequencies the supremum is taken on.
        """
        z = np.exp(1j * np.linspace(0.0, np.pi, points))
        return float(np.abs(np.polyval(self.b_q, z) / np.polyval(self.a, z)).max())


def lifted_closed_loop(dt: float, kp, kv, N: int) -> list[LiftedJoint]:
    """Lifted models of every joint of the PD-closed linearized loop.

    Parameters
    ----------
    dt : float
    kp, kv : (n,) array_like
        Feedback gains.
    N : int
        Samples per trial.
    """
    out = []
    impulse = np.zeros(N)
    impulse[0] = 1.0
    for p, v in zip(np.atleast_1d(kp), np.atleast_1d(kv), strict=True):
        _, a, b_q, b_v = closed_loop_filters(float(dt), float(p), float(v))
        out.append(LiftedJoint(lfilter(b_q, a, impulse), lfilter(b_v, a, impulse), a, b_q, b_v))
    return out
