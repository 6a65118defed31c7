"""Learning the patient: the sim-layer provider behind the model-based laws.

:class:`PatientModel` owns what is learned across trials. After every trial it

1. adds the trial's q, qd, qdd and applied joint torque to a
   :class:`~exo_ilc.dynamics.identification.PatientIdentifier` and re-estimates the
   patient's inertial parameters (differences between trials remove the repeating
   disturbance eta; the first trial alone leaves the prior);
2. corrects the identified model so that it reproduces the trial just run: the acceleration
   the model leaves unexplained along the trial, ``qdd - FD(q, qd, tau)``, is kept as a
   repeating disturbance of the model (eta and the model's residual error together);
3. linearizes the real sampled closed loop -- identified patient + the controller's computed
   torque (eq. 9) + PD + ZOH + RK4 -- along the trial
   (:func:`~exo_ilc.dynamics.linearize.closed_loop_jacobians`), an LTV lifted model
   (:class:`~exo_ilc.control.ltv.LTVLifted`);
4. optionally (:class:`PatientModelOptions` ``joint_model``, ``secant_pairs``,
   ``trust_region``; off by default, so a rigid patient learns as before) identifies joint
   friction, passive moments and a smooth residual beside inertia and adds their state
   derivatives to the LTV model, corrects the lifted model by the recorded trial pairs
   (:class:`~exo_ilc.control.secant.SecantLifted`) and scales the step by how well the
   last one was predicted; the law then takes one step per trial on that model;
5. with ``adaptive=True``, hands the identified arm to the plant as its new computed-torque
   model for the next trial (adaptive computed torque) and predicts the next trial under it.

It is the ``model_for`` of :class:`~exo_ilc.control.newton.NewtonILC` and, through
:meth:`PatientModel.lifted_for`, of the norm-optimal, gradient and inverse-model laws.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.ltv import LTVLifted
from exo_ilc.control.newton import LearnedModel
from exo_ilc.control.secant import SecantLifted, secant_pairs
from exo_ilc.dynamics.identification import Identification, PatientIdentifier
from exo_ilc.dynamics.joint_models import JointModel, joint_columns
from exo_ilc.dynamics.linearize import closed_loop_jacobians
from exo_ilc.dynamics.rigid_body import ArmModel, forward_dynamics_along, inverse_dynamics_along
from exo_ilc.errors import ExoIlcInputError, UpdateRefused
from exo_ilc.reference import Reference
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.sim.plant import StateBound

__all__ = ["PatientModelOptions", "PatientModel"]


@dataclass(frozen=True)
class PatientModelOptions:
    """Options of :class:`PatientModel` (and of the learned laws built on it).

    Attributes
    ----------
    adaptive : bool
        Hand the identified arm to the plant's computed-torque loop between trials.
    disturbance : {"repeating", "none"}
        Whether a disturbance that repeats every trial is assumed (identification from
        differences between trials) or none.
    window : int
        Latest trials used by the identification.
    stride : int
        Every stride-th sample enters the identification.
    prior_weight : float
        Weight of the nominal model as prior (see
        :class:`~exo_ilc.dynamics.identification.PatientIdentifier`).
    position_smoothing : int
        Samples of the zero-phase Savitzky-Golay window (order 4) applied to the measured q
        before it is used as the trial's trajectory and error (1: none). 21 samples remove
        white measurement noise above ~50 Hz and change a smooth 1 ms trajectory by < 1e-9.
    disturbance_smoothing : int
        Samples of the same filter applied to the model's repeating disturbance (the
        acceleration the identified model leaves unexplained): eta and the model error are
        smooth, the noise of a measured qdd is not (1: none).
    max_unexplained : float
        An identification is used only if an arm explains how the trials differ: its
        relative residual below 1 and below the prior's, and the prior's at most this (what
        the nominal arm leaves unexplained in the differences between trials at most this
        many times the differences of the motions themselves; measured on 5 s trials: 1.2-4.6
        for arm mismatches up to masses +35 %, 33-110 with a voluntary patient torque).
        A larger arm mismatch (masses +70 %: 10.2) passes if the fit then leaves at most
        ``strict_residual``. Otherwise a torque outside the arm model that changes between
        trials -- a patient's voluntary torque -- is at work: the arm used before (the
        prior at first) is kept, and all it leaves unexplained along the last trial is the
        model's repeating disturbance (the ILC assumption).
    strict_residual : float
        The relative residual an identification must reach when the prior's exceeds
        ``max_unexplained`` (measured: 1e-4-0.12 for masses x1.7-x2, 0.56-10.6 with a
        voluntary patient torque).
    growth, growth_floor : float
        Trust in the identification ends (for the rest of the run: the prior arm and the
        repeating disturbance from then on) when a trial whose input was computed on an
        identified arm ends with a max |e| more than ``growth`` times the trial before and
        above ``growth_floor`` rad: the arm that explained the earlier trials did not
        predict this one, so something outside it (a torque that changes between trials)
        was fitted as the arm.
    joint_model : JointModel, optional
        Also identify joint friction, passive moments and a smooth residual
        (:mod:`exo_ilc.dynamics.joint_models`); their state derivatives enter the LTV
        model (to first order in dt). None (default): inertia only.
    secant_pairs : int
        Correct the lifted model by the last this many (input change, error change) pairs
        of consecutive trials (:class:`~exo_ilc.control.secant.SecantLifted`); 0: off.
    trust_region : bool
        Scale the law's step by how well the last step was predicted: the ratio of the
        observed to the predicted decrease of the squared error norm below 0.25 halves the
        scale (down to 1/16), above 0.75 doubles it (up to 1).

    With any of the last three on, the law takes one step per trial on the corrected model
    (its rollouts know neither the joint model nor the correction).
    """

    adaptive: bool = False
    disturbance: str = "repeating"
    window: int = 4
    stride: int = 20
    prior_weight: float = 1e-12
    position_smoothing: int = 21
    disturbance_smoothing: int = 101
    max_unexplained: float = 10.0
    strict_residual: float = 0.2
    growth: float = 2.0
    growth_floor: float = 1e-2
    joint_model: JointModel | None = None
    secant_pairs: int = 0
    trust_region: bool = False

    @property
    def corrected(self) -> bool:
        """Whether the lifted model is corrected beyond the rigid arm (one step per trial)."""
        return self.joint_model is not None or self.secant_pairs > 0 or self.trust_region


def _smooth(q: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return q
    from scipy.signal import savgol_filter  # slow to import: only when a model smooths

    window = min(window | 1, (q.shape[0] - 1) | 1)
    return savgol_filter(q, window, min(4, window - 1), axis=0, mode="interp")


class _Learned(LearnedModel):
    """The corrected, identified closed loop at one input.

    The linearization along the model's trajectory is made when ``lifted`` is first read:
    an inner step whose rollout is rejected costs one rollout, not a linearization.
    """

    def __init__(self, owner: PatientModel, patient: ArmModel, controller: ArmModel, eta, x0):
        self._owner = owner
        self._patient = patient
        self._controller = controller
        self._eta = eta
        self._x0 = x0
        self._along = None
        self._lifted = None
        self.controller = None
        self.info = {}

    @property
    def lifted(self) -> LTVLifted:
        """The LTV lifted model along this input's trajectory (linearized on first use)."""
        if self._lifted is None:
            o = self._owner
            q, qd, u = self._along
            A, B = closed_loop_jacobians(
                self._patient.model,
                self._controller.model,
                o.reference.dt,
                q,
                qd,
                u,
                o.feedback.kp,
                o.feedback.kv,
                self._eta,
            )
            n = q.shape[1]
            self._joint_model_jacobians(A, q, qd)
            self._lifted = LTVLifted(A, B, np.hstack([np.eye(n), np.zeros((n, n))]))
            self._lifted = self._owner.correct(self._lifted)
        return self._lifted

    def _joint_model_jacobians(self, A, q, qd) -> None:
        """Add the identified joint torques' state derivatives to A (first order in dt)."""
        o = self._owner
        ident, jm = o.accepted, o.options.joint_model
        if jm is None or ident is None or not ident.joint_parameters.size:
            return
        n, dt, phi = q.shape[1], o.reference.dt, ident.joint_parameters
        _, dFq, dFv = joint_columns(jm, q, qd, derivatives=True)
        dtq = np.einsum("snpj,p->snj", dFq, phi)
        dtv = np.einsum("snpj,p->snj", dFv, phi)
        m = self._patient.model
        d = m.createData()
        for k in range(A.shape[0]):
            Mi = pin.computeMinverse(m, d, q[k])
            Mi = np.triu(Mi) + np.triu(Mi, 1).T
            A[k][n:, :n] -= dt * Mi @ dtq[k]
            A[k][n:, n:] -= dt * Mi @ dtv[k]

    def trajectory(self):
        """``(q, qd, u)`` along which this model is linearized (None before :meth:`at`)."""
        return self._along

    def at(self, q, qd, u, error) -> _Learned:
        out = _Learned(self._owner, self._patient, self._controller, self._eta, self._x0)
        out._along = (q, qd, u)
        out.error = error
        out.controller = self.controller
        out.info = self.info
        out.single_step, out.step_scale = self.single_step, self.step_scale
        return out

    def predict(self, u_ff: np.ndarray) -> _Learned:
        o = self._owner
        # The compiled engine (agrees with Pinocchio's, which the linearization
        # differentiates, to 1e-9 rad; a rollout is ~20 times faster).
        plant = NonlinearPlant(self._patient, self._controller, bound=o.bound, engine="compiled")
        res = plant.run_trial(u_ff, o.reference, o.feedback, x0=self._x0, eta=self._eta)
        d = res.data
        return self.at(d.q, d.qd, d.u, d.e)

    def inverse(self) -> np.ndarray:
        """The model's inverse dynamics along the reference, as a feedforward.

        ``u_ff = A_c(q_d)^-1 (RNEA_patient(q_d, qd_d, qdd_d - eta) - n_c(q_d, qd_d))``: the
        computed torque of the controller model c then produces the torque with which the
        identified patient, with the model's repeating disturbance eta, moves along the
        reference (the PD term is zero there). Exact in continuous time; the sampled loop
        (input held over each step) is within a few 1e-4 rad of it, and the Newton steps
        take it from there.
        """
        o = self._owner
        ref = o.reference
        tau = inverse_dynamics_along(self._patient, ref.q, ref.qd, ref.qdd - self._eta)
        return forward_dynamics_along(self._controller, ref.q, ref.qd, tau)


@dataclass
class PatientModel:
    """Provider of learned closed-loop models, one call per trial (see the module notes).

    Parameters
    ----------
    nominal : ArmModel
        The nominal arm (prior of the identification, first controller model).
    reference : Reference
    feedback : PDFeedback
    options : PatientModelOptions

    Attributes
    ----------
    history : list of Identification
        One per trial seen.
    """

    nominal: ArmModel
    reference: Reference
    feedback: PDFeedback
    options: PatientModelOptions = field(default_factory=PatientModelOptions)
    history: list = field(default_factory=list)

    def __post_init__(self):
        o = self.options
        self.identifier = PatientIdentifier(
            self.nominal,
            disturbance=o.disturbance,
            prior_weight=o.prior_weight,
            window=o.window,
            stride=o.stride,
            joint_model=o.joint_model,
        )
        self.inputs: list[np.ndarray] = []  # feedforward and error of every trial seen
        self.errors: list[np.ndarray] = []
        self.step_scale = 1.0
        self._predicted: tuple | None = None  # (lifted, u_ff, error) of the last step
        self.controller = self.nominal  # the plant's computed-torque model right now
        self.bound = StateBound()  # of the model's rollouts
        self.accepted: Identification | None = None
        self.rejected: list[int] = []
        self.distrusted_at: int | None = None
        self._identified_input = False
        self._last_error: float | None = None

    @property
    def latest(self) -> Identification | None:
        """The latest identification (None before the first trial)."""
        return self.history[-1] if self.history else None

    def explains(self, ident: Identification) -> bool:
        """Whether an arm explains the differences between the trials (see the options).

        Parameters
        ----------
        ident : Identification

        Returns
        -------
        bool
        """
        if ident.trials < 2 and self.options.disturbance == "repeating":
            return True  # the prior, by construction
        rel, prior = ident.relative_residual, ident.prior_relative_residual
        o = self.options
        return bool(
            rel < 1.0 and rel <= prior and (prior <= o.max_unexplained or rel <= o.strict_residual)
        )

    def identified_arm(self) -> ArmModel:
        """The arm in use as an ArmModel (nominal before the first trial).

        The last identification that :meth:`explains` the trials, unless trust has ended.
        """
        ident = self.accepted
        if ident is None:
            return self.nominal
        n = self.nominal
        return ArmModel(ident.model, n.collision_model, n.visual_model, n.urdf_path)

    @staticmethod
    def _unexplained(m, trial, q) -> np.ndarray:
        """``qdd - ABA(q, qd, tau)`` of model ``m`` along the trial (its repeating part)."""
        d = m.createData()
        with np.errstate(all="ignore"):
            aba = [pin.aba(m, d, q[i], trial.qd[i], trial.tau[i]) for i in range(len(q))]
        return trial.qdd - np.array(aba)

    def warm_start(self, trials) -> int:
        """Add earlier trials to the identification without a model update.

        This is for a session whose law is rebuilt for each new trial.

        Parameters
        ----------
        trials : iterable of TrialData
            Oldest first; trials without joint torques are skipped.

        Returns
        -------
        int
            Trials added.
        """
        added = 0
        for trial in trials:
            if trial.tau is None or trial.t.size != self.reference.t.size:
                continue
            q = _smooth(trial.q, self.options.position_smoothing)
            self.identifier.add_trial(trial.t, q, trial.tau, trial.qd, trial.qdd)
            added += 1
        return added

    def __call__(self, trial: TrialData) -> LearnedModel:
        """Identify from ``trial``, correct, linearize: the model for the next update.

        Parameters
        ----------
        trial : TrialData
            The trial just run.
        """
        if trial.tau is None:
            raise ExoIlcInputError(
                "learning the patient needs the joint torques of every trial (TrialData.tau): "
                "only the nonlinear plant records them"
            )
        if trial.t.size != self.reference.t.size:
            raise ExoIlcInputError(
                f"trial has {trial.t.size} samples, the reference {self.reference.t.size}"
            )
        o = self.options
        q = _smooth(trial.q, o.position_smoothing)
        err = float(np.abs(trial.q_ref - q).max())
        k = len(self.history) + 1
        if (
            self.distrusted_at is None
            and self._identified_input
            and self._last_error is not None
            and err > o.growth * self._last_error
            and err > o.growth_floor
        ):
            self.distrusted_at = k
            self.accepted = None
        self._last_error = err
        self.identifier.add_trial(trial.t, q, trial.tau, trial.qd, trial.qdd)
        ident = self.identifier.estimate()
        self.history.append(ident)
        finite = ident.eta is not None and bool(np.all(np.isfinite(ident.eta)))
        if self.distrusted_at is None and self.explains(ident) and finite:
            self.accepted = ident
            eta = ident.eta
        else:  # keep the arm used so far; all it leaves unexplained repeats
            self.rejected.append(len(self.history))
            eta = self._unexplained(self.identified_arm().model, trial, q)
            if not np.all(np.isfinite(eta)) and self.accepted is not None:
                # an identified arm whose forward dynamics break along this trial (a
                # non-physical fit of a patient that is no rigid arm): back to the prior
                self.accepted, self.distrusted_at = None, len(self.history)
                eta = self._unexplained(self.identified_arm().model, trial, q)
        self._identified_input = self.accepted is not None and self.accepted.trials >= 2
        patient = self.identified_arm()
        x0 = (q[0].copy(), trial.qd[0].copy())
        if not np.all(np.isfinite(eta)):
            raise UpdateRefused("the patient model's forward dynamics are not finite here")
        eta = _smooth(eta, o.disturbance_smoothing)
        info = {
            "identification_relative_residual": np.full(trial.n, ident.relative_residual),
            "identification_used": np.full(trial.n, float(self.accepted is ident)),
        }
        error = trial.q_ref - q
        self._update_trust(trial.u_ff, error)
        self.inputs, self.errors = (
            self.inputs[-8:] + [trial.u_ff.copy()],
            self.errors[-8:] + [error],
        )
        info["step_scale"] = np.full(trial.n, self.step_scale)
        base = _Learned(self, patient, self.controller, eta, x0)
        base.info = info
        base.single_step = o.corrected
        base.step_scale = self.step_scale
        if self.options.adaptive:
            # The next trial runs under the identified model: predict it there.
            base = _Learned(self, patient, patient, eta, x0)
            base.info = info
            base.controller = patient
            self.controller = patient
            return base.predict(trial.u_ff)
        return base.at(q, trial.qd, trial.u, error)

    def correct(self, lifted: LTVLifted):
        """The lifted model corrected by the recorded trial pairs (``secant_pairs``).

        Parameters
        ----------
        lifted : LTVLifted
            The model's LTV lifted model along the last trial.

        Returns
        -------
        LiftedModel
            ``lifted`` itself when the correction is off or no pair is recorded yet.
        """
        k = self.options.secant_pairs
        U, D = secant_pairs(self.inputs, self.errors, k) if k else ([], [])
        out = SecantLifted(lifted, U, D) if U else lifted
        self._predicted = (out, self.inputs[-1], self.errors[-1]) if self.inputs else None
        return out

    def _update_trust(self, u_ff: np.ndarray, error: np.ndarray) -> None:
        """Scale the next step by the observed / predicted decrease of the last one."""
        if not (self.options.trust_region and self._predicted is not None):
            return
        lifted, u_prev, e_prev = self._predicted
        du = u_ff - u_prev
        if not np.any(du):
            return
        before = float(np.sum(e_prev**2))
        predicted = before - float(np.sum((e_prev - lifted.P(du)) ** 2))
        observed = before - float(np.sum(error**2))
        ratio = observed / predicted if predicted > 0 else -1.0
        if ratio < 0.25:
            self.step_scale = max(self.step_scale / 2, 1 / 16)
        elif ratio > 0.75:
            self.step_scale = min(self.step_scale * 2, 1.0)

    def lifted_for(self, trial: TrialData) -> LTVLifted:
        """Only the LTV lifted model of the patient identified up to ``trial``.

        This is the ``model_for`` of the norm-optimal, gradient and inverse-model laws.

        Parameters
        ----------
        trial : TrialData
            The trial just run.

        Returns
        -------
        LTVLifted
        """
        return self(trial).lifted
