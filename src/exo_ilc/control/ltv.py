"""Lifted (trial-domain) models behind one interface: the LTV recursions and the LTI adapter.

A model-based ILC law needs four things from the lifted map P of feedforward changes to
position changes over one trial (N samples, n inputs, p outputs, strictly causal):
``P du``, ``P^T e``, the norm-optimal step ``argmin q ||e - P du||^2 + r ||du||^2`` and the
shifted inverse (``(P du)[1:] = e[1:]``). :class:`LiftedModel` is that interface;

* :class:`LTVLifted` -- the linear time-varying model ``x_{k+1} = A_k x_k + B_k du_k``,
  ``y_k = C x_k``, ``x_0 = 0`` (e.g. the real closed loop linearized along a trial). P is
  block lower-triangular (Np x Nn, 1.8 GB dense at N = 5001, n = p = 3): it is never formed.
  Products are forward (P) and backward (adjoint, P^T) recursions, O(N m^2) with m the
  state size; the norm-optimal step is the Riccati solution of the equivalent LQ tracking
  problem (Amann, Owens & Rogers 1996), O(N m^3). :meth:`LTVLifted.dense` builds P for small
  N (tests only).
* :class:`DecoupledLTI` -- per-joint LTI models (:class:`~exo_ilc.control.lifted.LiftedJoint`,
  the linearized loop of eq. 18) behind the same interface.

This module never imports Pinocchio: the matrices are data handed in by the sim layer.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from exo_ilc.control.lifted import LiftedJoint
from exo_ilc.errors import ExoIlcInputError

__all__ = ["LiftedModel", "LTVLifted", "DecoupledLTI"]


class LiftedModel(ABC):
    """Interface of a lifted model P: (N, n) feedforward changes -> (N, p) position changes."""

    N: int
    n: int
    p: int

    @abstractmethod
    def P(self, du: np.ndarray) -> np.ndarray:
        """P du for du of shape (N, n).

        Parameters
        ----------
        du : (N, n) array
            Feedforward changes (rad/s^2).

        Returns
        -------
        (N, p) array
            Output (position) changes.
        """

    @abstractmethod
    def PT(self, e: np.ndarray) -> np.ndarray:
        """P^T e for e of shape (N, p).

        Parameters
        ----------
        e : (N, p) array
            Output errors.

        Returns
        -------
        (N, n) array
        """

    @abstractmethod
    def norm_optimal_step(self, e: np.ndarray, q: float, r: float) -> np.ndarray:
        """``argmin_du q ||e - P du||^2 + r ||du||^2`` = ``(q P^T P + r I)^-1 q P^T e``.

        Parameters
        ----------
        e : (N, p) array
            Output errors of the trial just run.
        q, r : float
            Positive weights of the error and of the input change.

        Returns
        -------
        (N, n) array
            The feedforward change du.
        """

    @abstractmethod
    def solve_shifted(self, e: np.ndarray) -> np.ndarray:
        """du with ``(P du)[1:] = e[1:]`` and ``du[-1] = 0`` (the inverse of strictly causal P).

        Parameters
        ----------
        e : (N, p) array
            Output errors; ``e[0]`` is not used.

        Returns
        -------
        (N, n) array
        """

    def gain_peak(self, iterations: int = 30) -> float:
        """An estimate of sigma_max(P) by power iteration on P^T P (seeded).

        Parameters
        ----------
        iterations : int
            Power iterations.
        """
        x = np.random.default_rng(0).normal(size=(self.N, self.n))
        s = 0.0
        for _ in range(iterations):
            y = self.PT(self.P(x))
            s = float(np.linalg.norm(y))
            if s == 0:
                return 0.0
            x = y / s
        return float(np.sqrt(s))


class LTVLifted(LiftedModel):
    """Lifted model of an LTV system ``x_{k+1} = A_k x_k + B_k du_k``, ``y_k = C x_k``, x_0 = 0.

    Parameters
    ----------
    A : (N, m, m) array
    B : (N, m, n) array
        ``A[k], B[k]`` map sample k to k+1 (the last pair is unused: du[N-1] acts after the
        trial).
    C : (p, m) array

    Examples
    --------
    A double integrator sampled at 0.1 s, position out:

    >>> N, h = 4, 0.1
    >>> A = np.tile([[1.0, h], [0.0, 1.0]], (N, 1, 1))
    >>> B = np.tile([[h * h / 2], [h]], (N, 1, 1))
    >>> m = LTVLifted(A, B, np.array([[1.0, 0.0]]))
    >>> np.round(m.P(np.array([[1.0], [0.0], [0.0], [0.0]])).ravel(), 3).tolist()
    [0.0, 0.005, 0.015, 0.025]
    """

    def __init__(self, A, B, C):
        A, B, C = (np.ascontiguousarray(x, float) for x in (A, B, C))
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ExoIlcInputError(f"LTV A must have shape (N, m, m), got {A.shape}")
        N, m = A.shape[:2]
        if B.ndim != 3 or B.shape[:2] != (N, m):
            raise ExoIlcInputError(f"LTV B must have shape ({N}, {m}, n), got {B.shape}")
        if C.ndim != 2 or C.shape[1] != m:
            raise ExoIlcInputError(f"LTV C must have shape (p, {m}), got {C.shape}")
        for name, x in (("A", A), ("B", B), ("C", C)):
            if not np.all(np.isfinite(x)):
                raise ExoIlcInputError(f"LTV {name} contains NaN or Inf")
        self.A, self.B, self.C = A, B, C
        self.N, self.m, self.n, self.p = N, m, B.shape[2], C.shape[0]

    def _check(self, x, cols, name):
        x = np.asarray(x, float)
        if x.shape != (self.N, cols):
            raise ExoIlcInputError(f"{name} must have shape ({self.N}, {cols}), got {x.shape}")
        return x

    def states(self, du: np.ndarray) -> np.ndarray:
        """State deviations x (N, m) driven by du from x_0 = 0 (forward recursion).

        Parameters
        ----------
        du : (N, n) array
            Feedforward changes (rad/s^2).
        """
        from exo_ilc.control.ltv_kernels import states

        du = self._check(du, self.n, "du")
        return states(self.A, self.B, np.ascontiguousarray(du))

    def P(self, du):
        """P du: the time-varying state recursion driven by du, seen through C.

        Overrides :meth:`LiftedModel.P`.
        """
        return self.states(du) @ self.C.T

    def PT(self, e):
        """P^T e by the backward (adjoint) recursion ``mu_k = C^T e_k + A_k^T mu_(k+1)``.

        Overrides :meth:`LiftedModel.PT`.
        """
        # (P^T e)_j = B_j^T mu_{j+1},  mu_k = C^T e_k + A_k^T mu_{k+1},  mu_N = 0.
        from exo_ilc.control.ltv_kernels import adjoint

        e = self._check(e, self.p, "e")
        return adjoint(self.A, self.B, self.C.T, np.ascontiguousarray(e))

    def norm_optimal_step(self, e, q: float, r: float):
        """The Riccati solution of ``min q sum |e_k - y_k|^2 + r sum |du_k|^2`` (O(N m^3)).

        Overrides :meth:`LiftedModel.norm_optimal_step`.

        Notes
        -----
        Dynamic programming backwards with ``V_k(x) = x^T S_k x - 2 s_k^T x + c``,
        ``V_N = 0``: ``H = r I + B^T S B``, ``K = H^-1 B^T S A``,
        ``S_k = q C^T C + A^T S (A - B K)``, ``s_k = q C^T e_k + (A - B K)^T s``; then forward
        from x_0 = 0 with ``du_k = -K_k x_k + H_k^-1 B_k^T s_{k+1}``. The result equals
        ``(q P^T P + r I)^-1 q P^T e`` (checked against the dense matrix in the tests).
        """
        from exo_ilc.control.ltv_kernels import riccati_step

        e = self._check(e, self.p, "e")
        if not (q > 0 and r > 0):
            raise ExoIlcInputError("norm-optimal weights q and r must be positive")
        return riccati_step(self.A, self.B, self.C, np.ascontiguousarray(e), float(q), float(r))

    def solve_shifted(self, e):
        """du with ``C x_{k+1} = e_{k+1}`` (requires C B_k invertible, relative degree one).

        Overrides :meth:`LiftedModel.solve_shifted`.
        """
        e = self._check(e, self.p, "e")
        if self.p != self.n:
            raise ExoIlcInputError("the shifted inverse needs as many outputs as inputs")
        du = np.zeros((self.N, self.n))
        x = np.zeros(self.m)
        A, B, C = self.A, self.B, self.C
        for k in range(self.N - 1):
            Ax = A[k] @ x
            du[k] = np.linalg.solve(C @ B[k], e[k + 1] - C @ Ax)
            x = Ax + B[k] @ du[k]
        return du

    def dense(self) -> np.ndarray:
        """P as a dense (N p, N n) matrix, rows/columns sample-major (``k * p + i``).

        8 (N p)(N n) bytes: for small N only (tests).
        """
        N, n, p, m = self.N, self.n, self.p, self.m
        out = np.zeros((N * p, N * n))
        for j in range(N - 1):
            X = self.B[j]  # state at j+1 per unit input at j
            for k in range(j + 1, N):
                out[k * p : (k + 1) * p, j * n : (j + 1) * n] = self.C @ X
                if k < N - 1:
                    X = self.A[k] @ X
        _ = m
        return out


class DecoupledLTI(LiftedModel):
    """Per-joint LTI lifted models (eq. 18 under PD) behind :class:`LiftedModel`.

    Parameters
    ----------
    joints : list of LiftedJoint
        One per joint, all of N samples.
    """

    def __init__(self, joints: list[LiftedJoint]):
        self.joints = list(joints)
        if not self.joints:
            raise ExoIlcInputError("a decoupled lifted model needs at least one joint")
        self.N = self.joints[0].N
        self.n = self.p = len(self.joints)
        self._solvers: dict = {}

    def _cols(self, x, f):
        x = np.asarray(x, float)
        if x.shape != (self.N, self.n):
            raise ExoIlcInputError(f"signal must have shape ({self.N}, {self.n}), got {x.shape}")
        return np.column_stack([f(j, m, x[:, j]) for j, m in enumerate(self.joints)])

    def P(self, du):
        """P du joint by joint, each column through its joint's LTI model.

        Overrides :meth:`LiftedModel.P`.
        """
        return self._cols(du, lambda j, m, x: m.P(x))

    def PT(self, e):
        """P^T e joint by joint, each column through its joint's LTI model.

        Overrides :meth:`LiftedModel.PT`.
        """
        return self._cols(e, lambda j, m, x: m.PT(x))

    def norm_optimal_step(self, e, q, r):
        """The norm-optimal step per joint (each joint's normal-equation solver cached per q, r).

        Overrides :meth:`LiftedModel.norm_optimal_step`.

        Raises
        ------
        ExoIlcInputError
            When q or r is not positive.
        """
        if not (q > 0 and r > 0):
            raise ExoIlcInputError("norm-optimal weights q and r must be positive")
        key = (float(q), float(r))
        if key not in self._solvers:
            self._solvers[key] = [m.normal_solver(q, r) for m in self.joints]
        solvers = self._solvers[key]
        return self._cols(e, lambda j, m, x: solvers[j](q * m.PT(x)))

    def solve_shifted(self, e):
        """The shifted inverse per joint.

        Overrides :meth:`LiftedModel.solve_shifted`.
        """
        return self._cols(e, lambda j, m, x: m.solve_shifted(x))

    def gain_peak(self, iterations: int = 30) -> float:
        """max over joints of sup |H_q| (an upper bound of sigma_max(P); no iterations).

        Overrides :meth:`LiftedModel.gain_peak`.
        """
        return max(m.gain_peak() for m in self.joints)
