"""The residuals the identification fits, and their Jacobian (a part of its identifier).

:class:`TrialResiduals` is the part of
:class:`~exo_ilc.dynamics.identification.PatientIdentifier` that evaluates, at the parameters
``theta``, the acceleration residuals ``r = qdd - FD_pi(q, qd, tau - F phi)`` of every held
trial's strided samples and their Jacobian ``d r / d pi = A^-1 Y`` (``A^-1 F`` for the joint
model, central differences for the log length factors). The samples of all trials go through
:class:`~exo_ilc.dynamics.compiled_regressor.CompiledChain` at once; the per-sample Pinocchio
loop (:meth:`TrialResiduals._residuals_per_sample`) is kept for joint kinds the batched form
does not take, and as the reference it is tested against
(``tests/test_identification_compiled.py``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["TrialResiduals"]


class TrialResiduals:
    """Residuals and Jacobian of the held trials (mixed into the identifier).

    The identifier provides ``_model``, ``_data``, ``_trials`` (MeasuredTrial), ``stride``,
    ``_cols``, ``_pin``, ``_nphi``, ``_phi``, ``_placements``, ``_theta_size``,
    ``_set_theta`` and ``_chain`` (a CompiledChain or None).
    """

    def _residuals(self, theta, with_jacobian: bool):
        """Acceleration residuals (K, S, n) and their Jacobian wrt pi (K, S, n, p).

        All samples of all trials in one compiled call
        (:class:`~exo_ilc.dynamics.compiled_regressor.CompiledChain`); for a joint kind it
        does not take, one Pinocchio call per sample (:meth:`_residuals_per_sample`, the
        reference the compiled form is tested against).
        """
        if self._chain is None:
            return self._residuals_per_sample(theta, with_jacobian)
        self._set_theta(theta)
        model, K = self._model, len(self._trials)
        q, v, qdd, tau, F = self._stacked()
        n, p, nphi, ni = model.nv, self._theta_size, self._nphi, self._pin
        if nphi:
            tau = tau - F @ self._phi
        with np.errstate(all="ignore"):  # non-finite at an extreme step: handled below
            a, Mi, Y = self._chain.dynamics(model, q, v, tau, with_jacobian)
            r = (qdd - a).reshape(K, -1, n)
            G = None
            if with_jacobian:
                G = np.empty((q.shape[0], n, p))
                G[:, :, :ni] = Mi @ Y[:, :, self._cols]
                if nphi:  # r = qdd - FD(q, v, tau - F phi): d r / d phi = A^-1 F
                    G[:, :, p - nphi :] = Mi @ F
                G = G.reshape(K, -1, n, p)
                self._length_columns(theta, G)
        return self._finite(r, G)

    def _stacked(self):
        """The held trials' strided samples, stacked: q, qd, qdd, tau (K S, n), F or None."""
        key = tuple(id(tr) for tr in self._trials)
        if self._stack_key != key:
            idx = np.arange(0, self._trials[0].t.size, self.stride)
            parts = [
                np.concatenate([getattr(tr, name)[idx] for tr in self._trials])
                for name in ("q", "qd", "qdd", "tau")
            ]
            F = np.concatenate([tr.F for tr in self._trials]) if self._nphi else None
            self._stack, self._stack_key = (*parts, F), key
        return self._stack

    def _length_columns(self, theta, G) -> None:
        """The Jacobian's log-length columns: central differences of the residuals."""
        if not self._placements:
            return
        step = 1e-6
        for c in range(len(self._placements)):
            hi, lo = theta.copy(), theta.copy()
            hi[self._pin + c] += step
            lo[self._pin + c] -= step
            rh, _ = self._residuals(hi, False)
            rl, _ = self._residuals(lo, False)
            G[..., self._pin + c] = (rh - rl) / (2 * step)
        self._set_theta(theta)

    @staticmethod
    def _finite(r, G):
        if not (np.all(np.isfinite(r)) and (G is None or np.all(np.isfinite(G)))):
            # An extreme trial step of the optimizer (overflowing exp): a large finite
            # residual makes it step back.
            r = np.where(np.isfinite(r), r, 1e10)
            if G is not None:
                G = np.where(np.isfinite(G), G, 0.0)
        return r, G

    def _residuals_per_sample(self, theta, with_jacobian: bool):
        """:meth:`_residuals` with one Pinocchio call per sample (any joint kind)."""
        self._set_theta(theta)
        model, data, K = self._model, self._data, len(self._trials)
        q, v, qdd, tau, F = self._stacked()
        n, p, nphi, ni = model.nv, self._theta_size, self._nphi, self._pin
        if nphi:
            tau = tau - F @ self._phi
        B = q.shape[0]
        a = np.empty((B, n))
        aba, minv, reg = pin.aba, pin.computeMinverse, pin.computeJointTorqueRegressor
        if not with_jacobian:
            for b in range(B):
                a[b] = aba(model, data, q[b], v[b], tau[b])
            return self._finite((qdd - a).reshape(K, -1, n), None)
        Mi = np.empty((B, n, n))
        Y = np.empty((B, n, 10 * n))
        for b in range(B):
            qb, vb = q[b], v[b]
            ab = aba(model, data, qb, vb, tau[b])
            a[b] = ab
            # (reshaped: for one joint Pinocchio returns these as 1-D arrays)
            Mi[b] = np.reshape(minv(model, data, qb), (n, n))
            Y[b] = np.reshape(reg(model, data, qb, vb, ab), (n, -1))
        G = np.empty((B, n, p))
        G[:, :, :ni] = Mi @ Y[:, :, self._cols]
        if nphi:  # r = qdd - FD(q, v, tau - F phi): d r / d phi = A^-1 F
            G[:, :, p - nphi :] = Mi @ F
        G = G.reshape(K, -1, n, p)
        self._length_columns(theta, G)
        return self._finite((qdd - a).reshape(K, -1, n), G)
