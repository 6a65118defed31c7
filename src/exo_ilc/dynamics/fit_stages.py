"""The least-squares solves of one identification (a part of its identifier's estimate).

:class:`StagedFit` is the problem :meth:`~exo_ilc.dynamics.identification.PatientIdentifier.
estimate` solves at the trials held: the scaled, demeaned acceleration residuals stacked on
prior rows (``R (pi - centre) / s``), their Jacobian in the log-Cholesky coordinates theta,
and the staged solve of the module notes of :mod:`exo_ilc.dynamics.identification` -- a
moderate prior on everything, then a continuation that anchors the structural null
directions, then, if some directions are excited too weakly for the noise, a refit with them
held at the prior.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.optimize import least_squares

from exo_ilc.dynamics.identified import unidentified_parameters

__all__ = ["StagedFit"]


def _stack(*priors):
    """Prior rows ``(R, c)`` of several kinds as one ``(R, c)``."""
    return np.vstack([a for a, _ in priors]), np.concatenate([b for _, b in priors])


class StagedFit:
    """One estimate's least-squares problem and its staged solve.

    Parameters
    ----------
    ident : PatientIdentifier
        The identifier (its trials, prior, scales and residuals).
    w : (K,) array
        The trials' weights.
    data_scale : float
        Factor of the data rows (1 / (RMS acceleration x sqrt(rows))).
    """

    def __init__(self, ident, w: np.ndarray, data_scale: float):
        self.ident, self.w, self.data_scale = ident, w, data_scale
        self.p = ident._theta_size
        self._cache: dict = {}

    def rows(self, R, centre):
        """Prior rows ``R`` (scaled by the parameters' scales) pulling pi towards ``centre``.

        Parameters
        ----------
        R : (m, p) array
        centre : (p,) array

        Returns
        -------
        (R, c)
            The rows and their own centres, as :meth:`evaluate` takes them.
        """
        return R, (R / self.ident._scale) @ centre

    def evaluate(self, theta, prior):
        """Residual vector, its Jacobian in theta and the data Jacobian G at ``theta``.

        The last evaluation is kept (the solver asks for the residual, then the Jacobian).

        Parameters
        ----------
        theta : (p,) array
        prior : (R, c)
            Prior rows R (scaled) pulling phi towards c (the rows' own centres).

        Returns
        -------
        res, J, G
        """
        ident, w, data_scale, p = self.ident, self.w, self.data_scale, self.p
        R, c = prior
        key = theta.tobytes() + R.tobytes() + c.tobytes()
        cache = self._cache
        if key not in cache:
            cache.clear()
            r, G = ident._residuals(theta, True)
            with np.errstate(over="ignore", invalid="ignore"):
                pi, dpi = ident._pi_and_jac(theta)
            if not (np.all(np.isfinite(pi)) and np.all(np.isfinite(dpi))):
                # An extreme trial step (overflowing exp): large finite residuals make
                # the optimizer step back.
                pi = np.where(np.isfinite(pi), pi, 1e10)
                dpi = np.where(np.isfinite(dpi), dpi, 0.0)
            # r = qdd - FD and d FD / d pi = -A^-1 Y, so d r / d pi = +A^-1 Y = G.
            W = R / ident._scale
            res = np.concatenate([data_scale * ident._scaled_rows(r, w).ravel(), W @ pi - c])
            J = np.vstack([data_scale * (ident._scaled_rows(G, w).reshape(-1, p) @ dpi), W @ dpi])
            cache[key] = (res, J, G)
        return cache[key]

    def solve(self, theta_start, prior, tol=1e-12, evaluations=None):
        """Levenberg-Marquardt from ``theta_start``.

        Parameters
        ----------
        theta_start : (p,) array
        prior : (R, c)
        tol : float
            ``xtol`` (``ftol`` at least 1e-10, ``gtol`` a hundredth of it).
        evaluations : int, optional
            Residual evaluations (default the identifier's ``max_evaluations``).

        Returns
        -------
        theta, (res, J, G)
            The solution and its :meth:`evaluate`.
        """
        sol = least_squares(
            lambda th: self.evaluate(th, prior)[0],
            theta_start,
            jac=lambda th: self.evaluate(th, prior)[1],
            method="lm",
            x_scale="jac",
            xtol=tol,
            ftol=max(tol, 1e-10),
            gtol=tol * 1e-2,
            max_nfev=evaluations or self.ident.max_evaluations,
        )
        return sol.x, self.evaluate(sol.x, prior)

    def excitation(self, G):
        """The scaled regressor of the residuals, its SVD and numerical rank.

        Parameters
        ----------
        G : (K, S, n, p) array
            The data Jacobian of :meth:`evaluate`.

        Returns
        -------
        Gs, sv, vt, rank
        """
        ident = self.ident
        Gs = ident._scaled_rows(G, self.w).reshape(-1, self.p) * ident._scale
        _, sv, vt = np.linalg.svd(Gs, full_matrices=False)
        rank = int(np.sum(sv > ident.rank_tolerance * sv[0])) if sv[0] > 0 else 0
        return Gs, sv, vt, rank

    def staged(self, theta0):
        """The staged solve from ``theta0``.

        1) a moderate prior on everything (fast, slightly biased); 2) continuation: the
        structural null directions (no effect on the dynamics of these motions) pulled
        moderately towards the prior, then anchored weakly where that left them, the weak
        prior elsewhere -- well conditioned, and unbiased in the end (holding them firmly at
        the prior can contradict physical consistency: the null components are not free once
        the identifiable ones are fixed); 3) excitation and noise at that fit (SVD of the
        scaled regressor of the residuals) and, if some directions are excited too weakly
        for the noise, a refit with them held at the prior.

        Parameters
        ----------
        theta0 : (p,) array
            The start (the prior, or the last estimate).

        Returns
        -------
        theta, res, J, rank, estimable, unidentified
            The fit, its residual vector and Jacobian, the regressor's rank, which
            parameters a basis of the estimable combinations names, and what is not
            identified (:func:`~exo_ilc.dynamics.identified.unidentified_parameters`).
        """
        ident, p, rows = self.ident, self.p, self.rows
        weak = rows(np.diag(np.sqrt(np.maximum(ident.prior_weight, ident._ridge))), ident._prior_pi)
        estimable = np.zeros(p, bool)
        unidentified = None
        moderate = rows(np.sqrt(ident.start_weight) * np.eye(p), ident._prior_pi)
        theta, (res, J, G) = self.solve(theta0, moderate, tol=1e-6, evaluations=20)
        held = None
        for stage in range(2):
            steps = ((ident.start_weight, 1e-8, True), (1e-4 * ident.start_weight, 1e-12, False))
            for anchor_weight, tol, at_prior in steps:
                Gs, sv, vt, rank = self.excitation(G)
                phi, _ = ident._pi_and_jac(theta)
                centre = ident._prior_pi if at_prior else phi
                prior = _stack(weak, rows(np.sqrt(anchor_weight) * vt[rank:], centre))
                if held is not None:
                    prior = _stack(prior, held)
                theta, (res, J, G) = self.solve(theta, prior, tol=tol)
            nprior = prior[0].shape[0]
            if stage == 1:
                break
            dof = max(Gs.shape[0] - rank, 1)
            sigma = float(np.sqrt(np.sum((res[:-nprior] / self.data_scale) ** 2) / dof))
            good = (np.arange(sv.size) < rank) & (sigma < ident.max_relative_error * sv)
            n_good = int(good.sum())
            # Name a basis of the estimable combinations: QR with column pivoting.
            _, _, piv = scipy.linalg.qr(Gs, mode="economic", pivoting=True)
            estimable[piv[:n_good]] = True
            unidentified = unidentified_parameters(
                Gs, piv, rank, n_good, ident.parameter_names, ident.rank_tolerance
            )
            if n_good == rank:
                break
            held = rows(np.sqrt(ident.rho_fixed) * vt[n_good:rank], ident._prior_pi)
        return theta, res, J, rank, estimable, unidentified
