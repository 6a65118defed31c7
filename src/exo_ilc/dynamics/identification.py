"""Inertial parameters of the patient's arm from trial data (joint-torque regressor, log-Cholesky).

The rigid-body dynamics are linear in the ten dynamic parameters of every body,
``tau = Y(q, qd, qdd) pi`` (Pinocchio's :func:`pinocchio.computeJointTorqueRegressor`), with
``pi_b = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the joint frame
(``Inertia.toDynamicParameters``). On the exoskeleton the measured motion also carries a
disturbance eta(t) of eq. (11), (19) that *repeats* from trial to trial and acts as a
generalized acceleration::

    qdd_k(t) = FD_pi(q_k(t), qd_k(t), tau_k(t)) + eta(t),      k = 1, 2, ... (trials)

A fit of one smooth trial cannot tell eta from the state-dependent terms (gravity above all):
both are smooth functions of time along one motion. Two trials that move differently can.
:class:`PatientIdentifier` therefore fits, in acceleration space, the trial-to-trial
*differences*: with the (weighted) mean over trials removed at every time sample,

    r_k(t) = [qdd_k - FD_pi(x_k, tau_k)](t) - mean_j [qdd_j - FD_pi(x_j, tau_j)](t),

eta cancels exactly and pi is what explains how the trials differ (a fixed-effects
estimator). ``disturbance="none"``: the plain residual ``qdd_k - FD_pi`` (one trial suffices).

Physical consistency: each body is its log-Cholesky coordinates theta (Rucker & Wensing 2022;
``LogCholeskyParameters``), every theta a physical body, so ``least_squares`` is unconstrained.
Analytic Jacobian: ``d FD / d pi = -A(q)^-1 Y(q, qd, FD)`` times ``d pi / d theta``.

Prior and base parameters: residual rows are weighted against prior rows
``sqrt(rho) (pi - pi_prior) / s`` (s a per-body scale: mass, mass x length, mass x
length^2; 0.1 for a log length factor). The identifiable (base) combinations come from the
numerical rank of the stacked, scaled regressor of the differences (SVD; a basis of them is
named by QR with column pivoting, ``scipy.linalg.qr``):

* directions below the rank tolerance are not determined by the motions seen; they are
  reported -- as parameters without effect (a zero regressor column: on the paper's arm the
  upper arm's mass, since it turns about a fixed point) or as parameters not separately
  identifiable (a non-zero column that depends linearly on the others: on the paper's arm
  three of the upper arm's rotational inertias), see :mod:`exo_ilc.dynamics.identified`
  -- and left to the weak prior and physical consistency (holding them at the prior can
  contradict physical consistency once the identifiable combinations are fixed);
* directions whose standard error exceeds ``max_relative_error`` of their scale (too still,
  too short or too noisy a trial) are reported and held at the prior (weight ``rho_fixed``);
* the others get the weak ``prior_weight``.

Also identified, optionally: the length of the segment before every joint with a non-zero
placement (a log factor on the placement), since a length mismatch is not representable by
inertias alone.

Beside inertia, optionally: joint friction, passive moments and a smooth residual
(:mod:`exo_ilc.dynamics.joint_models`). The body parameters live in
:mod:`exo_ilc.dynamics.inertia`, the result in :mod:`exo_ilc.dynamics.identified`, measured
data in :mod:`exo_ilc.dynamics.trial_data`; their public names are importable from here. The
residuals are evaluated in :mod:`exo_ilc.dynamics.fit_residuals`, the staged least-squares
solve in :mod:`exo_ilc.dynamics.fit_stages`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg

from exo_ilc.dynamics.compiled_regressor import CompiledChain
from exo_ilc.dynamics.fit_residuals import TrialResiduals
from exo_ilc.dynamics.fit_stages import StagedFit
from exo_ilc.dynamics.identified import Identification
from exo_ilc.dynamics.inertia import (
    PARAMETER_NAMES,
    inertia_from_log_cholesky,
    log_cholesky_from_inertia,
)
from exo_ilc.dynamics.joint_models import JointModel, joint_columns
from exo_ilc.dynamics.rigid_body import ArmModel, forward_dynamics_along
from exo_ilc.dynamics.trial_data import (
    MeasuredTrial,
    check_finite,
    most_redundant,
    zero_phase_derivatives,
)
from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError

__all__ = [
    "PARAMETER_NAMES",
    "log_cholesky_from_inertia",
    "inertia_from_log_cholesky",
    "zero_phase_derivatives",
    "check_finite",
    "Identification",
    "PatientIdentifier",
]


@dataclass
class PatientIdentifier(TrialResiduals):
    """Identifies the patient's inertial parameters from the trials seen so far.

    Parameters
    ----------
    nominal : ArmModel
        The prior (the nominal model); bodies of zero prior mass (the paper's fictive body 1)
        stay massless.
    disturbance : {"repeating", "none"}
        "repeating": a disturbance eta(t) common to all trials is assumed and removed by
        fitting differences between trials (needs >= 2 trials that move differently; with one
        trial every parameter stays at the prior). "none": the plain residual is fitted.
    prior_weight : float
        rho of the prior rows of estimable parameters; the data rows are accelerations
        relative to the RMS measured acceleration, averaged over the rows, so rho = 1e-6
        makes a 10 % change of a parameter cost as much as a 1e-4 relative RMS residual.
    rho_fixed : float
        Weight of the prior rows of parameters the data cannot estimate (held at the prior).
    window : int
        How many trials are kept; beyond it the most redundant one is dropped (the older of
        the two whose trajectories are closest), so the trials that excite the model stay.
    forgetting : float
        Weight ``forgetting^(age)`` of a trial (1: all trials of the window weigh the same).
    stride : int
        Every stride-th sample enters the fit (1 ms samples are strongly correlated).
    smoothing : float
        Window (s) of the Savitzky-Golay filter for derivatives not given.
    rank_tolerance : float
        Relative pivot below which a regressor column counts as dependent.
    max_relative_error : float
        Largest standard error, relative to the parameters' scales, of an estimable
        combination (singular direction of the scaled regressor).
    max_evaluations : int
        Residual evaluations per least-squares solve.
    start_weight : float
        Prior weight of the first, fast solve whose result anchors the structurally
        unidentifiable directions.
    lengths : bool
        Also identify a length factor of every non-zero joint placement (the segment a
        joint hangs from: on the paper's arm the upper arm, which places the elbow), as
        ``log`` of the factor; its derivative is a central difference.
    joint_model : JointModel, optional
        Joint torques ``F(q, qd) phi`` beside inertia (:mod:`exo_ilc.dynamics.joint_models`)
        in the same fit (acceleration ``FD(q, qd, tau - F phi)``; the residual's parameters
        with the ridge ``joint_model.ridge``). None (default): inertia only.
    warm_fit : bool
        Start each :meth:`estimate` at the previous result (True: fewer solver steps) or at
        the prior (False: an estimate depends on the trials held only, bit for bit).
    """

    nominal: ArmModel
    disturbance: str = "repeating"
    prior_weight: float = 1e-12
    rho_fixed: float = 1.0
    window: int = 4
    forgetting: float = 1.0
    stride: int = 20
    smoothing: float = 0.05
    rank_tolerance: float = 1e-7
    max_relative_error: float = 0.05
    max_evaluations: int = 40
    start_weight: float = 1e-6
    lengths: bool = True
    joint_model: JointModel | None = None
    warm_fit: bool = True
    _trials: list = field(default_factory=list, repr=False)
    _theta: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.disturbance not in ("repeating", "none"):
            raise ExoIlcInputError(
                f"identification disturbance must be 'repeating' or 'none', "
                f"got {self.disturbance!r}"
            )
        if not (self.prior_weight > 0 and self.rho_fixed > 0):
            raise ExoIlcInputError("identification prior weights must be positive")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise ExoIlcInputError(f"identification window must be >= 1, got {self.window!r}")
        if not (isinstance(self.stride, int) and self.stride >= 1):
            raise ExoIlcInputError(f"identification stride must be >= 1, got {self.stride!r}")
        if not 0 < self.forgetting <= 1:
            raise ExoIlcInputError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        m = self.nominal.model
        self._model = pin.Model(m)
        self._data = self._model.createData()
        self.body_ids = tuple(i for i in range(1, m.njoints) if m.inertias[i].mass > 0)
        if not self.body_ids:
            raise ExoIlcInputError("the nominal model has no body with mass to identify")
        self.body_names = tuple(m.names[i] for i in self.body_ids)
        self._prior_theta = np.concatenate(
            [log_cholesky_from_inertia(m.inertias[i]) for i in self.body_ids]
        )
        self._prior_pi = np.concatenate(
            [m.inertias[i].toDynamicParameters() for i in self.body_ids]
        )
        scales = []
        for i in self.body_ids:
            inert = m.inertias[i]
            mass = inert.mass
            length = max(
                float(np.linalg.norm(inert.lever)), float(np.sqrt(np.trace(inert.inertia) / mass))
            )
            scales.append([mass] + [mass * length] * 3 + [mass * length**2] * 6)
        self._scale = np.concatenate(scales)
        # Columns of the full regressor (10 per joint) that belong to identified bodies.
        self._cols = np.concatenate([np.arange(10 * (i - 1), 10 * i) for i in self.body_ids])
        self._placements = {
            j: m.jointPlacements[j].translation.copy()
            for j in range(1, m.njoints)
            if self.lengths and np.linalg.norm(m.jointPlacements[j].translation) > 0
        }
        self.length_joints = tuple(m.names[j] for j in self._placements)
        nk = len(self._placements)
        self._pin = self._cols.size  # inertial parameters
        self._prior_theta = np.concatenate([self._prior_theta, np.zeros(nk)])
        self._prior_pi = np.concatenate([self._prior_pi, np.zeros(nk)])
        self._scale = np.concatenate([self._scale, np.full(nk, 0.1)])
        self.parameter_names = tuple(
            f"{b}.{name}" for b in self.body_names for name in PARAMETER_NAMES
        ) + tuple(f"{j}.log_length" for j in self.length_joints)
        # Joint-model parameters (N m per unit column) after the inertial and length ones.
        jm, n = self.joint_model, m.nv
        self.joint_names = jm.names(n, [m.names[j] for j in range(1, m.njoints)]) if jm else ()
        nj = len(self.joint_names)
        self._nphi = nj
        self._phi = np.zeros(nj)
        self._part = jm.part_of(n) if jm else np.zeros(0, int)
        self._prior_theta = np.concatenate([self._prior_theta, np.zeros(nj)])
        self._prior_pi = np.concatenate([self._prior_pi, np.zeros(nj)])
        self._scale = np.concatenate([self._scale, np.ones(nj)])
        self._ridge = np.zeros(self._prior_pi.size)
        if jm and "residual" in jm.parts:
            self._ridge[self._pin + nk :][self._part == jm.parts.index("residual")] = jm.ridge
        self.parameter_names = self.parameter_names + self.joint_names
        self.excluded = 0
        try:
            self._chain = CompiledChain(self._model)
        except UnsupportedChainError:
            self._chain = None  # e.g. a joint of two coordinates: the per-sample loop
        self._stack_key = None

    def _explained(self, theta, w, acc_scale, relative, prior_relative) -> dict:
        """Share of what the prior leaves (mean square) that each part removes, measured.

        ``"inertia"``: the fit with every joint-model parameter at zero, against the prior;
        each joint-model part: the fit with that part's parameters at zero, against the
        full fit. Empty when nothing was fitted.
        """
        if not (acc_scale > 0 and prior_relative > 0):
            return {}
        base = prior_relative**2

        def relative_without(mask):
            th = theta.copy()
            th[self._theta_size - self._nphi :][mask] = 0.0
            r, _ = self._residuals(th, False)
            return float(np.sqrt(np.mean(self._scaled_rows(r, w) ** 2))) / acc_scale

        nphi = self._nphi
        out = {"inertia": (base - relative_without(np.ones(nphi, bool)) ** 2) / base}
        for i, part in enumerate(self.joint_model.parts if nphi else ()):
            out[part] = (relative_without(self._part == i) ** 2 - relative**2) / base
        out["unexplained"] = relative**2 / base
        self._set_theta(theta)
        return out

    def add_trial(self, t, q, tau, qd=None, qdd=None, accepted: bool = True) -> bool:
        """Add one trial's samples (a trial not accepted never enters the fit).

        Parameters
        ----------
        t : (N,) array
            Uniform time grid (s); every trial must use the same grid.
        q : (N, n) array
            Joint positions (rad), measured.
        tau : (N, n) array
            Joint torques applied (N m).
        qd, qdd : (N, n) arrays, optional
            Velocities and accelerations; when omitted (or when only qdd is), they come from a
            zero-phase Savitzky-Golay filter of q (:func:`zero_phase_derivatives`) and q is
            replaced by its smoothed version.
        accepted : bool
            False for a trial marked rejected or excluded (by the therapist, the session or
            a check): it is counted in ``excluded`` and never enters the identification.

        Returns
        -------
        bool
            Whether the trial was added.

        Raises
        ------
        ExoIlcInputError
            On shapes that do not match, NaN/Inf (naming sample and column), or a time grid
            different from the earlier trials'.
        """
        if not accepted:
            self.excluded += 1
            return False
        n = self._model.nv
        t = np.asarray(t, float)
        if t.ndim != 1 or t.size < 3:
            raise ExoIlcInputError("trial time grid must be 1-D with >= 3 samples")
        check_finite("t", t[:, None], ("t",))
        signals = {"q": q, "tau": tau, "qd": qd, "qdd": qdd}
        for name, x in list(signals.items()):
            if x is None:
                continue
            x = np.asarray(x, float)
            if x.shape != (t.size, n):
                raise ExoIlcInputError(
                    f"trial data {name!r} must have shape ({t.size}, {n}), got {x.shape}"
                )
            check_finite(name, x)
            signals[name] = x
        if self._trials and (
            self._trials[0].t.shape != t.shape or not np.allclose(self._trials[0].t, t)
        ):
            raise ExoIlcInputError("every trial of an identification must share one time grid")
        q, tau, qd, qdd = (signals[k] for k in ("q", "tau", "qd", "qdd"))
        if qd is None or qdd is None:
            q, qd_f, qdd_f = zero_phase_derivatives(t, q, self.smoothing)
            qd = qd_f if qd is None else qd
            qdd = qdd_f
        idx = np.arange(0, t.size, self.stride)
        F = joint_columns(self.joint_model, q[idx], qd[idx]) if self._nphi else None
        self._trials.append(MeasuredTrial(t, q, qd, qdd, tau, F))
        if len(self._trials) > self.window:
            del self._trials[most_redundant(self._trials)]
        return True

    @property
    def trials(self) -> int:
        """Trials held (at most ``window``)."""
        return len(self._trials)

    @property
    def held(self) -> tuple:
        """The trials held, oldest first (``MeasuredTrial``: t, q, qd, qdd, tau, F)."""
        return tuple(self._trials)

    def _set_theta(self, theta: np.ndarray) -> None:
        for b, i in enumerate(self.body_ids):
            self._model.inertias[i] = inertia_from_log_cholesky(theta[10 * b : 10 * b + 10])
        for c, (j, trans) in enumerate(self._placements.items()):
            self._model.jointPlacements[j].translation = trans * np.exp(theta[self._pin + c])
        self._phi = np.array(theta[self._pin + len(self._placements) :], float)

    def _pi_and_jac(self, theta):
        """Physical parameters (dynamic, log length factors, joint model) and d/d theta."""
        pis, jacs = [], []
        for b in range(len(self.body_ids)):
            lc = pin.LogCholeskyParameters(theta[10 * b : 10 * b + 10])
            pis.append(lc.toDynamicParameters())
            jacs.append(lc.calculateJacobian())
        pis.append(theta[self._pin :])
        jacs.append(np.eye(len(self._placements) + self._nphi))
        return np.concatenate(pis), scipy.linalg.block_diag(*jacs)

    @property
    def _theta_size(self) -> int:
        return self._pin + len(self._placements) + self._nphi

    def joint_torque(self, q, qd) -> np.ndarray:
        """The identified joint-model torque ``F(q, qd) phi`` (N m) at samples (S, n).

        Parameters
        ----------
        q, qd : (S, n) arrays

        Returns
        -------
        (S, n) array
            Zeros without a joint model.
        """
        q = np.atleast_2d(np.asarray(q, float))
        return joint_columns(self.joint_model, q, qd) @ self._phi if self._nphi else 0 * q

    def _weights(self) -> np.ndarray:
        K = len(self._trials)
        return self.forgetting ** np.arange(K - 1, -1, -1, dtype=float)

    def _demean(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        if self.disturbance == "none":
            return x
        mean = np.tensordot(w, x, axes=(0, 0)) / w.sum()
        return x - mean[None]

    def _scaled_rows(self, x, w):
        sw = np.sqrt(w).reshape((-1,) + (1,) * (x.ndim - 1))
        return sw * self._demean(x, w)

    def estimate(self) -> Identification:
        """Fit the parameters to the trials held (see the module notes).

        Returns
        -------
        Identification

        Raises
        ------
        ExoIlcInputError
            When no trial was added.
        """
        if not self._trials:
            raise ExoIlcInputError("identification needs at least one trial")
        w = self._weights()
        warm = self.warm_fit and self._theta is not None
        theta0 = self._theta if warm else self._prior_theta
        acc = np.stack([tr.qdd[:: self.stride] for tr in self._trials])
        acc_scale = float(np.sqrt(np.mean(self._scaled_rows(acc, w) ** 2)))
        if acc_scale <= 1e-12:  # a still trial: scale by what the prior leaves instead
            r0, _ = self._residuals(theta0, False)
            acc_scale = float(np.sqrt(np.mean(self._scaled_rows(r0, w) ** 2)))
        if self.disturbance == "repeating" and len(self._trials) < 2:
            acc_scale = 0.0
        nrows = int(np.prod(acc.shape))
        data_scale = 1.0 / (acc_scale * np.sqrt(nrows)) if acc_scale > 0 else 0.0
        fit = StagedFit(self, w, data_scale)
        if acc_scale > 0:
            theta, res, J, rank, estimable, unidentified = fit.staged(theta0)
            messages = [] if unidentified is None else list(unidentified.messages())
        else:
            theta, rank, estimable = self._prior_theta.copy(), 0, np.zeros(fit.p, bool)
            prior = fit.rows(np.sqrt(self.rho_fixed) * np.eye(fit.p), self._prior_pi)
            res, J, _ = fit.evaluate(theta, prior)
            if self.disturbance == "repeating":
                messages = [
                    "one trial cannot separate the repeating disturbance from the model: "
                    "every parameter held at the prior"
                ]
            else:
                messages = [
                    "the trials show nothing the prior does not explain: every parameter "
                    "held at the prior (" + ", ".join(self.parameter_names) + ")"
                ]
        self._theta = theta
        self._set_theta(theta)
        return self._identification(
            theta, res, J, w, (acc_scale, data_scale, nrows), rank, estimable, messages
        )

    def _identification(self, theta, res, J, w, scales, rank, estimable, messages):
        """The result at the fit ``theta``.

        Its residual against the prior's, the standard errors (prior rows included), what
        each part explains and eta along the last trial.
        """
        acc_scale, data_scale, nrows = scales
        fitted = res[:nrows] / data_scale if acc_scale > 0 else np.zeros(1)
        residual_rms = float(np.sqrt(np.sum(fitted**2) / nrows)) if acc_scale > 0 else 0.0
        relative = residual_rms / acc_scale if acc_scale > 0 else 0.0
        prior_relative = 0.0
        if acc_scale > 0:  # what the prior leaves of the same signal, for comparison
            r0, _ = self._residuals(self._prior_theta, False)
            prior_relative = float(np.sqrt(np.mean(self._scaled_rows(r0, w) ** 2))) / acc_scale
            self._set_theta(theta)
        # Covariance of pi: sigma^2 (J^T J)^+ in theta (prior rows included), mapped to pi.
        pi, dpi = self._pi_and_jac(theta)
        dof = max(nrows - rank, 1)
        sigma2 = float(np.sum(res[:nrows] ** 2) / dof)
        _, sv, vt = np.linalg.svd(J, full_matrices=False)
        keep = sv > 1e-12 * sv[0]
        cov_theta = sigma2 * (vt[keep].T / sv[keep] ** 2) @ vt[keep]
        se = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", dpi, cov_theta, dpi), 0.0))
        se[~estimable] = np.inf
        explained = self._explained(theta, w, acc_scale, relative, prior_relative)
        last = self._trials[-1]
        tau = last.tau - self.joint_torque(last.q, last.qd)
        eta = last.qdd - forward_dynamics_along(self._model, last.q, last.qd, tau, self._data)
        nb, ni, nk = len(self.body_ids), self._pin, len(self._placements)
        return Identification(
            model=pin.Model(self._model),
            body_names=self.body_names,
            parameters=pi[:ni].reshape(nb, 10),
            prior=self._prior_pi[:ni].reshape(nb, 10),
            standard_errors=se[:ni].reshape(nb, 10),
            estimable=estimable[:ni].reshape(nb, 10),
            length_joints=self.length_joints,
            length_factors=np.exp(pi[ni : ni + nk]),
            length_standard_errors=np.exp(pi[ni : ni + nk]) * se[ni : ni + nk],
            length_estimable=estimable[ni : ni + nk],
            joint_parameter_names=self.joint_names,
            joint_parameters=pi[ni + nk :].copy(),
            joint_standard_errors=se[ni + nk :].copy(),
            explained=explained,
            excluded=self.excluded,
            rank=rank,
            residual_rms=residual_rms,
            relative_residual=relative,
            eta=eta,
            prior_relative_residual=prior_relative,
            trials=len(self._trials),
            messages=tuple(messages),
        )
