"""The patient's increment, estimated from the trials, and the closed loop it makes.

Between two trials of the same movement the recorded joint torque and motion both change.
:class:`IncrementEstimator` fits the linear map from the change of motion to the change of
torque, time-varying along the trial,

    d tau(t) = M(t) d qdd(t) + C(t) d qd(t) + K(t) d q(t),                          (I1)

with ``M, C, K`` (n x n each) linear in time between ``knots`` equally spaced knots. Over
every pair of trials the squared residuals of (I1) sum to ``k`` times those of the same model
about the trials' per-sample mean, so the fit needs only per-sample sums over the trials
(first and second moments of ``z = (qdd, qd, q)`` and ``tau``): adding a trial is O(N n^2),
refitting is one (3 n J)-square solve shared by the n torque rows. The regulariser pulls the
coefficients towards a prior (the nominal arm's own increment along the trial, from the sim
layer) with a weight relative to the data, and penalises their change between knots; the
estimate is the prior while there is no pair, and well posed after one.

:func:`increment_closed_loop` combines the estimate with what is known exactly -- the
exoskeleton's computed-torque controller ``tau = A(q) u + n(q, qd)``, ``u = u_ff + Kp e +
Kv ed`` linearized along the trial (``dtau = A du_ff + T_q dq + T_v dqd``) and its
zero-order hold -- into the lifted LTV model of a feedforward change to a position change,

    x_{k+1} = (Phi_k + Gamma_k [T_q, T_v]_k) x_k + Gamma_k A_k du_k,   x = (dq, dqd),   (I2)

``(Phi, Gamma)`` the exact sampling of the patient's increment ``M dqdd + C dqd + K dq =
dtau`` over one sample (matrix exponential). This module never imports Pinocchio: the
controller's linearization is data handed in by the sim layer.
"""

from __future__ import annotations

import numpy as np

from exo_ilc.control.ltv import LTVLifted
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "IncrementEstimator",
    "Increment",
    "increment_closed_loop",
    "stable_closed_loop",
    "blended",
    "hat_basis",
    "expm_batched",
]


def expm_batched(Z: np.ndarray) -> np.ndarray:
    """The matrix exponential of every matrix of a stack (scaling and squaring, Taylor 12).

    ``Z`` is scaled by a power of two to a 1-norm of at most 1/2, where the Taylor series to
    degree 12 is accurate to 1e-16 relative, then squared back. Vectorised over the stack (one
    NumPy product per term and squaring for all matrices, where SciPy's ``expm`` loops).

    Parameters
    ----------
    Z : (..., m, m) array

    Returns
    -------
    (..., m, m) array

    Examples
    --------
    >>> float(np.round(expm_batched(np.array([[[0.0, 1.0], [-1.0, 0.0]]]))[0, 0, 1], 12))
    0.841470984808
    """
    Z = np.asarray(Z, float)
    norm = float(np.abs(Z).sum(axis=-2).max()) if Z.size else 0.0
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    A = Z / 2.0**s
    eye = np.broadcast_to(np.eye(Z.shape[-1]), Z.shape)
    E, term = eye + A, A
    for k in range(2, 13):
        term = term @ A / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def hat_basis(N: int, knots: int) -> np.ndarray:
    """Piecewise-linear (hat) functions on ``knots`` equally spaced knots over N samples.

    Parameters
    ----------
    N : int
        Samples.
    knots : int
        Knots (>= 1; one knot: a constant).

    Returns
    -------
    (N, knots) array
        Rows sum to one.

    Examples
    --------
    >>> hat_basis(5, 3).tolist()
    [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]
    """
    if knots <= 1:
        return np.ones((N, 1))
    s = np.linspace(0.0, knots - 1.0, N)
    j = np.arange(knots)
    return np.clip(1.0 - np.abs(s[:, None] - j[None, :]), 0.0, 1.0)


class Increment:
    """``M(t), C(t), K(t)`` of (I1) along a trial, and what the fit says of itself.

    Parameters
    ----------
    M, C, K : (N, n, n) arrays
    pairs : int
        Trials in the fit minus one (0: the prior alone).
    residual : float
        Relative residual of the fit, ``|d tau - fit| / |d tau|`` over the data (nan: none).
    """

    def __init__(self, M, C, K, pairs: int, residual: float):
        self.M, self.C, self.K = M, C, K
        self.pairs, self.residual = int(pairs), float(residual)


class IncrementEstimator:
    """Least-squares estimate of the patient's increment (I1) from the trials so far.

    Parameters
    ----------
    N, n : int
        Samples per trial and joints.
    dt : float
        Sample time (s), for the pre-filter.
    knots : int
        Knots of the piecewise-linear time variation of ``M, C, K`` (5: 135 numbers for
        three joints).
    prior_weight : float
        Weight of the prior relative to the data: the prior counts as ``prior_weight``
        times the data's own mean diagonal of the (column-scaled) normal matrix.
    smoothness : float
        Weight, on the same scale, of the change of the coefficients between knots.
    cutoff : float or None
        Corner frequency (Hz) of the zero-phase Butterworth low-pass applied to q, qd, qdd
        and tau alike before the fit (the same linear filter on both sides keeps (I1);
        derived accelerations of noisy encoders are otherwise mostly noise). None: none.
    forgetting : float in (0, 1]
        Weight of a trial falls by this factor with every newer trial (1: all alike); a pair
        of trials weighs the product of its two trials' weights.
    """

    def __init__(
        self,
        N: int,
        n: int,
        dt: float,
        knots: int = 5,
        prior_weight: float = 1e-3,
        smoothness: float = 1e-3,
        cutoff: float | None = None,
        forgetting: float = 1.0,
    ):
        if N < 3 or n < 1:
            raise ExoIlcInputError(f"increment estimator: needs N >= 3 and n >= 1, got {N}, {n}")
        if not (1 <= int(knots) <= N):
            raise ExoIlcInputError(f"increment estimator: knots must be in [1, {N}], got {knots}")
        self.N, self.n, self.dt = int(N), int(n), float(dt)
        self.knots = int(knots)
        self.prior_weight, self.smoothness = float(prior_weight), float(smoothness)
        self.cutoff = cutoff
        if not (0.0 < forgetting <= 1.0):
            raise ExoIlcInputError(
                f"increment estimator: forgetting must be in (0, 1], got {forgetting}"
            )
        self.forgetting = float(forgetting)
        self._sos = None
        if cutoff is not None:
            nyquist = 0.5 / self.dt
            if not (0 < cutoff < nyquist):
                raise ExoIlcInputError(
                    f"increment estimator: cutoff must be in (0, {nyquist:g}) Hz, got {cutoff}"
                )
            from scipy.signal import butter  # only with a pre-filter (slow to import)

            self._sos = butter(2, cutoff / nyquist, output="sos")
        self.phi = hat_basis(self.N, self.knots)
        d = 3 * self.n
        self.k = 0
        self.weight = 0.0
        self._s1z = np.zeros((self.N, d))
        self._s2z = np.zeros((self.N, d, d))
        self._s1t = np.zeros((self.N, self.n))
        self._s2zt = np.zeros((self.N, d, self.n))
        self._s2t = np.zeros(self.N)

    def filtered(self, x: np.ndarray) -> np.ndarray:
        """``x`` (N, k) through the zero-phase pre-filter (unchanged without one).

        Parameters
        ----------
        x : (N, k) array
        """
        if self._sos is None or self.N <= 15:
            return x
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(self._sos, x, axis=0)

    def add(self, q, qd, qdd, tau) -> None:
        """Add one trial's signals to the sums (each (N, n); non-finite: refused).

        Parameters
        ----------
        q, qd, qdd : (N, n) arrays
            Positions, velocities, accelerations (rad, rad/s, rad/s^2).
        tau : (N, n) array
            Joint torque the exoskeleton applied (N m).
        """
        parts = [np.asarray(x, float) for x in (qdd, qd, q, tau)]
        for name, x in zip(("qdd", "qd", "q", "tau"), parts, strict=True):
            if x.shape != (self.N, self.n):
                raise ExoIlcInputError(
                    f"increment estimator: {name} must be ({self.N}, {self.n}), got {x.shape}"
                )
            if not np.all(np.isfinite(x)):
                bad = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
                raise ExoIlcInputError(f"increment estimator: {name} is not finite at sample {bad}")
        z = self.filtered(np.hstack(parts[:3]))
        t = self.filtered(parts[3])
        self.k += 1
        if self.forgetting < 1.0:
            f = self.forgetting
            self.weight *= f
            for x in (self._s1z, self._s2z, self._s1t, self._s2zt, self._s2t):
                x *= f
        self.weight += 1.0
        self._s1z += z
        self._s2z += z[:, :, None] * z[:, None, :]
        self._s1t += t
        self._s2zt += z[:, :, None] * t[:, None, :]
        self._s2t += np.einsum("si,si->s", t, t)

    def _scatter(self):
        k = self.weight
        szz = self._s2z - self._s1z[:, :, None] * self._s1z[:, None, :] / k
        szt = self._s2zt - self._s1z[:, :, None] * self._s1t[:, None, :] / k
        stt = self._s2t - np.einsum("si,si->s", self._s1t, self._s1t) / k
        return szz, szt, stt

    def fit(self, prior: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Increment:
        """The regularised estimate of ``M, C, K`` along the trial.

        Parameters
        ----------
        prior : tuple of three (N, n, n) arrays
            ``(M0, C0, K0)``: what the increment is believed to be without data (the
            nominal arm's along the last trial).

        Returns
        -------
        Increment
            The prior itself while fewer than two trials were added.
        """
        n, J, d = self.n, self.knots, 3 * self.n
        M0, C0, K0 = (np.asarray(x, float) for x in prior)
        theta0_s = np.concatenate([M0, C0, K0], axis=2)  # (N, n, 3n): rows tau_i
        if theta0_s.shape != (self.N, n, d):
            raise ExoIlcInputError(f"increment prior must be three ({self.N}, {n}, {n}) arrays")
        if self.k < 2:
            return Increment(M0, C0, K0, 0, float("nan"))
        szz, szt, stt = self._scatter()
        phi = self.phi
        # prior on the knots: least-squares projection of the per-sample prior
        gram = phi.T @ phi
        theta0 = np.linalg.solve(gram, np.einsum("sj,sia->jia", phi, theta0_s).reshape(J, -1))
        theta0 = theta0.reshape(J, n, d)  # (J, n, 3n)
        # normal equations in the unknowns x[j, a] per torque row (shared by the rows)
        G = np.einsum("sj,sl,sab->jalb", phi, phi, szz).reshape(J * d, J * d)
        b = np.einsum("sj,sai->jai", phi, szt).reshape(J * d, n)
        scale = np.sqrt(np.maximum(np.einsum("jaja->ja", G.reshape(J, d, J, d)), 0.0))
        scale = scale.mean(axis=0)  # per regressor column
        scale = np.where(scale > 0, scale, 1.0)
        S = np.tile(1.0 / scale, J)
        Gs = G * S[:, None] * S[None, :]
        level = float(np.trace(Gs)) / (J * d)
        D = np.diff(np.eye(J), axis=0)  # (J-1, J)
        L = np.kron(D.T @ D, np.eye(d)) if J > 1 else np.zeros((d, d))
        R = level * (self.prior_weight * np.eye(J * d) + self.smoothness * L)
        x0 = theta0.transpose(0, 2, 1).reshape(J * d, n) / S[:, None]  # scaled prior
        rhs = b * S[:, None] + R @ x0
        xs = np.linalg.solve(Gs + R, rhs)
        x = xs * S[:, None]  # (J*d, n): coefficient of regressor (j, a) in tau_i
        theta = x.reshape(J, d, n).transpose(0, 2, 1)  # (J, n, 3n)
        fit_ss = float(np.einsum("ai,ab,bi->", x, G, x) - 2 * np.einsum("ai,ai->", x, b))
        total = float(stt.sum())
        residual = np.sqrt(max(total + fit_ss, 0.0) / total) if total > 0 else float("nan")
        theta_s = np.einsum("sj,jia->sia", phi, theta)
        M, C, K = theta_s[:, :, :n], theta_s[:, :, n : 2 * n], theta_s[:, :, 2 * n :]
        return Increment(M, C, K, self.k - 1, residual)


def _well_posed_mass(M: np.ndarray, M0: np.ndarray) -> np.ndarray:
    """M with its symmetric part kept positive definite (at least 5 % of the prior's scale)."""
    Ms = 0.5 * (M + M.transpose(0, 2, 1))
    w, V = np.linalg.eigh(Ms)
    floor = 0.05 * np.linalg.eigvalsh(0.5 * (M0 + M0.transpose(0, 2, 1))).min(axis=1)
    floor = np.maximum(floor, 1e-12)
    w = np.maximum(w, floor[:, None])
    return np.einsum("sij,sj,skj->sik", V, w, V)


def increment_closed_loop(
    increment: Increment,
    A: np.ndarray,
    T_q: np.ndarray,
    T_v: np.ndarray,
    dt: float,
    prior_mass: np.ndarray | None = None,
) -> LTVLifted:
    """The lifted LTV model (I2): feedforward change -> position change, along the trial.

    Parameters
    ----------
    increment : Increment
        The patient's ``M, C, K`` along the trial.
    A : (N, n, n) array
        The controller's mass matrix along the trial (``dtau / du_ff``).
    T_q, T_v : (N, n, n) arrays
        The controller torque's total derivatives in the state at fixed feedforward
        (computed torque and PD: ``d(A u + n)/dq - A Kp`` and ``d n/dqd - A Kv``).
    dt : float
        Sample time (s); the torque is held over each sample.
    prior_mass : (N, n, n) array, optional
        Scale below which the estimated M's symmetric part is not allowed to fall (default
        the controller's A).

    Returns
    -------
    LTVLifted
        State ``(dq, dqd)``, output ``dq``.
    """
    M, C, K = increment.M, increment.C, increment.K
    N, n = M.shape[:2]
    Mw = _well_posed_mass(M, A if prior_mass is None else prior_mass)
    Minv = np.linalg.inv(Mw)
    Z = np.zeros((N, 3 * n, 3 * n))
    Z[:, :n, n : 2 * n] = np.eye(n)
    Z[:, n : 2 * n, :n] = -Minv @ K
    Z[:, n : 2 * n, n : 2 * n] = -Minv @ C
    Z[:, n : 2 * n, 2 * n :] = Minv
    E = expm_batched(Z * dt)
    Phi, Gamma = E[:, : 2 * n, : 2 * n], E[:, : 2 * n, 2 * n :]
    A_cl = Phi + Gamma @ np.concatenate([T_q, T_v], axis=2)
    B_cl = Gamma @ A
    Cout = np.hstack([np.eye(n), np.zeros((n, n))])
    return LTVLifted(A_cl, B_cl, Cout)


def blended(
    increment: Increment, prior: tuple[np.ndarray, np.ndarray, np.ndarray], weight
) -> Increment:
    """``weight * estimate + (1 - weight) * prior`` for each of ``M, C, K``.

    Parameters
    ----------
    increment : Increment
        The fitted ``M, C, K`` (its ``pairs`` and ``residual`` are kept).
    prior : tuple of three (N, n, n) arrays
        ``(M0, C0, K0)``.
    weight : float or (N,) array
        The estimate's weight, one for the trial or one per sample.

    Returns
    -------
    Increment
    """
    w = np.asarray(weight, float)
    if w.ndim == 1:
        w = w[:, None, None]
    mixed = [
        w * f + (1.0 - w) * p0
        for f, p0 in zip((increment.M, increment.C, increment.K), prior, strict=True)
    ]
    return Increment(*mixed, increment.pairs, increment.residual)


def stable_closed_loop(
    increment: Increment,
    prior: tuple[np.ndarray, np.ndarray, np.ndarray],
    A: np.ndarray,
    T_q: np.ndarray,
    T_v: np.ndarray,
    dt: float,
    prior_mass: np.ndarray | None = None,
    growth: float = 0.005,
    window: int = 11,
) -> tuple[LTVLifted, Increment, float]:
    """(I2) with the estimate drawn towards the prior where its sampled loop is unstable.

    Where the data say little (a hold between two movements, the start of a trial) the fitted
    ``M, C, K`` can be anything, and a sample whose closed-loop transition ``A_cl,k`` of (I2)
    has an eigenvalue beyond ``1 + growth`` in modulus makes the lifted model grow by that
    factor every sample (measured on a 4 s reach-and-return of the musculoskeletal arm: a
    response of 1e240 rad to a constant input, frozen in continuous time stable -- the
    instability is the sampled PD's). At those samples, and ``window`` samples around them,
    the estimate is blended with the prior, the blend halving the estimate's weight until
    every sample's transition is within (after eight halvings: the prior alone, whose loop
    is the nominal PD's). Elsewhere the estimate is kept as fitted.

    Parameters
    ----------
    increment : Increment
        The fitted ``M, C, K``.
    prior : tuple of three (N, n, n) arrays
        ``(M0, C0, K0)``, the nominal arm's increment.
    A, T_q, T_v, dt, prior_mass :
        As for :func:`increment_closed_loop`.
    growth : float
        Largest per-sample growth of the sampled closed loop kept (0.005: 0.5 %).
    window : int
        Samples (odd) over which a sample's blend extends to its neighbours.

    Returns
    -------
    tuple
        ``(LTVLifted, Increment, weight)``: the model, the estimate it was built from and
        the least weight of the fitted estimate along the trial (1: kept as fitted).
    """
    N = increment.M.shape[0]
    w = np.ones(N)
    current = increment
    half = max(int(window), 1) // 2
    for halving in range(10):
        lifted = increment_closed_loop(current, A, T_q, T_v, dt, prior_mass)
        radius = np.abs(np.linalg.eigvals(lifted.A)).max(axis=1)
        bad = ~(radius <= 1.0 + growth)  # NaN too
        if not bad.any():
            return lifted, current, float(w.min())
        w[bad] = 0.0 if halving >= 8 else 0.5 * w[bad]
        padded = np.pad(w, half, mode="edge")
        w = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1).min(axis=1)
        current = blended(increment, prior, w)
    return increment_closed_loop(current, A, T_q, T_v, dt, prior_mass), current, float(w.min())
