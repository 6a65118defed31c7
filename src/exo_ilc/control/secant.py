"""The lifted model corrected by the recorded trials: a multi-secant (Broyden) update.

A model-based ILC step ``du = (q P^T P + r I)^-1 q P^T e`` converges on the real plant J
while P and J agree in sign and roughly in gain (Bristow, Tharayil, Alleyne 2006). When the
patient is not the model's kind of arm (a musculoskeletal arm seen through a rigid-body
model: measured, a flexion input there moves the elbow ten times more than the shoulder,
which the rigid model does not predict) they do not, and the step diverges. The trials
themselves measure J along the directions the law has already moved in: consecutive trials
give pairs ``(du_i, de_i) = (u_(i+1) - u_i, e_(i+1) - e_i)`` with ``de_i ~ -J du_i``.

:class:`SecantLifted` is ``P_s = P + (D - P U) (U^T U + mu I)^-1 U^T``, with U, D the
stacked recent ``du_i`` and ``-de_i``: the smallest change of P (in Frobenius norm, the
multi-secant form of Broyden's "good" update) that reproduces the recorded pairs,
``P_s U = D`` (up to mu). Products with it are products with P plus a rank-m term, so
the norm-optimal step on it is solved by conjugate gradients on the normal equations
(their condition is ``1 + q sigma_max(P)^2 / r``, small for the weights used; a few tens
of iterations, each one product with P and one with P^T).
"""

from __future__ import annotations

import numpy as np

from exo_ilc.control.ltv import LiftedModel
from exo_ilc.errors import ExoIlcInputError

__all__ = ["SecantLifted", "secant_pairs"]


def secant_pairs(inputs, errors, pairs: int):
    """``(U, D)``: the last ``pairs`` input changes and the error decreases they caused.

    Parameters
    ----------
    inputs, errors : sequence of (N, n) arrays
        Feedforward and tracking error of consecutive trials, oldest first.
    pairs : int
        Most pairs kept (the newest).

    Returns
    -------
    U, D : lists of (N, n) arrays
        ``u_(i+1) - u_i`` and ``e_i - e_(i+1)`` (so that ``P du ~ -de``); pairs whose input
        did not change are skipped.
    """
    U, D = [], []
    for i in range(max(0, len(inputs) - 1 - pairs), len(inputs) - 1):
        du = inputs[i + 1] - inputs[i]
        if float(np.linalg.norm(du)) > 0:
            U.append(du)
            D.append(errors[i] - errors[i + 1])
    return U, D


class SecantLifted(LiftedModel):
    """P corrected to reproduce recorded trial pairs (see the module notes).

    Parameters
    ----------
    base : LiftedModel
        The model's lifted P (e.g. the LTV model along the last trial).
    U, D : sequence of (N, n) arrays
        Input changes and the output changes they caused (``P_s U = D``).
    mu : float
        Relative ridge of the pairs' Gram matrix (``mu`` times its largest eigenvalue):
        nearly parallel pairs do not blow up the correction.
    cg_iterations : int
        Most conjugate-gradient iterations of a step.
    cg_tolerance : float
        Relative residual at which conjugate gradients stop.
    """

    def __init__(
        self,
        base: LiftedModel,
        U,
        D,
        mu: float = 1e-6,
        cg_iterations: int = 200,
        cg_tolerance: float = 1e-8,
    ):
        if len(U) != len(D) or not U:
            raise ExoIlcInputError("a secant correction needs one output change per input change")
        self.base = base
        self.N, self.n, self.p = base.N, base.n, base.p
        self._U = np.stack([np.asarray(u, float).ravel() for u in U], axis=1)
        Dm = np.stack([np.asarray(d, float).ravel() for d in D], axis=1)
        PU = np.stack([base.P(np.asarray(u, float)).ravel() for u in U], axis=1)
        gram = self._U.T @ self._U
        gram = gram + mu * float(np.linalg.eigvalsh(gram).max()) * np.eye(gram.shape[0])
        self._C = Dm - PU  # what the model got wrong on the recorded pairs
        self._Ginv = np.linalg.inv(gram)
        self.cg_iterations, self.cg_tolerance = int(cg_iterations), float(cg_tolerance)
        self.pairs = len(U)
        #: How much of the recorded output changes the model alone missed (relative).
        self.model_miss = float(np.linalg.norm(self._C) / max(np.linalg.norm(Dm), 1e-300))

    def P(self, du):
        """``P du + C G^-1 U^T du`` (the model plus the secant correction).

        Overrides :meth:`LiftedModel.P`.
        """
        du = np.asarray(du, float)
        c = self._Ginv @ (self._U.T @ du.ravel())
        return self.base.P(du) + (self._C @ c).reshape(self.N, self.p)

    def PT(self, e):
        """``P^T e + U G^-1 C^T e``.

        Overrides :meth:`LiftedModel.PT`.
        """
        e = np.asarray(e, float)
        c = self._Ginv @ (self._C.T @ e.ravel())
        return self.base.PT(e) + (self._U @ c).reshape(self.N, self.n)

    def norm_optimal_step(self, e, q: float, r: float):
        """``(q P_s^T P_s + r I)^-1 q P_s^T e`` by conjugate gradients, from the model's step.

        Overrides :meth:`LiftedModel.norm_optimal_step`.
        """
        if not (q > 0 and r > 0):
            raise ExoIlcInputError("norm-optimal weights q and r must be positive")
        e = np.asarray(e, float)

        def normal(x):
            return q * self.PT(self.P(x)) + r * x

        b = q * self.PT(e)
        x = self.base.norm_optimal_step(e, q, r)
        res = b - normal(x)
        p = res.copy()
        rr = float(np.sum(res * res))
        stop = (self.cg_tolerance * float(np.linalg.norm(b))) ** 2
        for _ in range(self.cg_iterations):
            if rr <= stop:
                break
            Ap = normal(p)
            alpha = rr / float(np.sum(p * Ap))
            x = x + alpha * p
            res = res - alpha * Ap
            rr_new = float(np.sum(res * res))
            p = res + (rr_new / rr) * p
            rr = rr_new
        return x

    def solve_shifted(self, e):
        """The base model's shifted inverse (the correction has no causal inverse).

        Overrides :meth:`LiftedModel.solve_shifted`.
        """
        return self.base.solve_shifted(e)
