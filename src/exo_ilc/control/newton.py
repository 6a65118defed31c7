"""Newton-type ILC: norm-optimal steps on a model re-identified and re-linearized every trial.

After every trial the sim layer's provider (``model_for(trial)``) returns a
:class:`LearnedModel`: the closed loop as it is now understood -- the patient's arm as
identified from the trials so far, corrected so that it reproduces the trial just run (the
acceleration it leaves unexplained is kept as a repeating disturbance) -- linearized along
that trial into an LTV lifted model (:class:`~exo_ilc.control.ltv.LiftedModel`). The law
then takes the norm-optimal step of Amann-Owens on it,

    u+ = u + (q P_k^T P_k + r I)^-1 q P_k^T e_k,

which on an exact model is a (regularized) Newton step for the nonlinear equation
``e(u) = 0`` (Avrachenkov 1998). Optionally it iterates on the model before the next trial
(``inner_iterations`` > 1: Gauss-Newton on the corrected model, each iteration a simulation
of the model and a fresh linearization), so the nonlinearity of the first large correction
is resolved on the model, not on the patient.

With actuator torque limits (a ``torque_map`` handed in by the sim layer, law
``constrained_newton_ilc``) every step is instead a sparse QP (OSQP,
:class:`~exo_ilc.control.qp.LiftedQP` with ``coupled=True``): the same objective,
the LTV model's state equations as equality rows, and the torque of the next command,
predicted through the computed-torque map of eq. (9) linearized along the trajectory,
within ``margin`` times the limits; while the error is large the QP is repeated on the
model (sequential QP).

This module never imports Pinocchio or the simulator: everything model-related is behind
``model_for``, ``torque_map`` and :class:`LearnedModel`.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from exo_ilc.control.base import (
    LearningLaw,
    LearningUpdate,
    PDFeedback,
    TrialData,
    as_integer,
    as_number,
)
from exo_ilc.control.ltv import LiftedModel, LTVLifted
from exo_ilc.control.qp import LiftedQP
from exo_ilc.control.torque_limits import TorqueMap, effective_command
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged

__all__ = ["LearnedModel", "NewtonILC", "MAX_INNER"]

#: Largest number of model steps per trial (``inner_iterations``).
MAX_INNER = 1000


class LearnedModel(ABC):
    """The closed loop as a learned model sees it at one input (built by the sim layer).

    Attributes
    ----------
    lifted : LiftedModel
        Linearization around that input's trajectory.
    error : (N, n) array
        The tracking error q_d - q the model predicts (or measured, for the trial itself).
    controller : object or None
        Model for the plant's computed-torque loop from the next trial on (None: unchanged).
    info : dict
        Diagnostics for the run records (per-joint arrays).
    single_step : bool
        The model is a corrected linear model whose rollouts do not include the correction
        (a secant-corrected lifted model, joint torques outside the rigid arm): the law
        takes one step per trial on ``lifted``, no inner iterations and no inverse start.
    step_scale : float
        Factor on that step (a trust region set by the provider from how well the last
        step was predicted).
    """

    lifted: LiftedModel
    error: np.ndarray
    controller: object | None = None
    info: dict
    single_step: bool = False
    step_scale: float = 1.0

    @abstractmethod
    def predict(self, u_ff: np.ndarray) -> LearnedModel:
        """The same model at another feedforward (a simulation and a new linearization).

        Parameters
        ----------
        u_ff : (N, n) array
            Feedforward (rad/s^2) to simulate on the model.
        """

    def trajectory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The model's trajectory at its input: ``(q, qd, u)``, u the outer-loop command.

        What the limit-aware step evaluates the torque map along when it iterates on the
        model (:meth:`NewtonILC.update` with a torque map). The default has none.

        Returns
        -------
        tuple of three (N, n) arrays or None
        """
        return None

    def inverse(self) -> np.ndarray | None:
        """A feedforward at which the model follows the reference (its inverse dynamics).

        The starting point of the inner solve when the error is large (see
        :meth:`NewtonILC.update`). The default has none.

        Returns
        -------
        (N, n) array or None
            Feedforward (rad/s^2), or None when the model offers no inverse.
        """
        return None


class NewtonILC(LearningLaw):
    """Norm-optimal ILC on the re-identified, re-linearized closed loop (Newton-type ILC).

    Parameters
    ----------
    model_for : callable
        ``model_for(trial) -> LearnedModel`` (the sim layer's provider; it owns the
        identification state across trials).
    q, r : float
        Norm-optimal weights on the error and on the input change (only r/q matters).
        r/q = 1e-8 on 1 ms samples leaves the step about a 16 Hz bandwidth (|P| of the
        double integrator is 1/w^2), so measurement noise above it is not learned.
    inner_iterations : int
        Norm-optimal steps per trial; every step after the first simulates the model at the
        new input and re-linearizes there (Gauss-Newton on the model).
    inner_threshold : float
        Inner iterations only while the (predicted) max |e| exceeds this (rad): below it
        the step is small and its linearization error, quadratic in the step, negligible.
    max_halvings : int
        Backtracking of an inner step: halved at most this often until the model's
        predicted error (2-norm) decreases.
    name : str, optional
    torque_map : callable, optional
        ``torque_map(trial) -> TorqueMap`` along the trial just run with the next trial's
        limits (the sim layer's ``"trial_torque_map"``). Given, the law is limit-aware: see
        :meth:`update` (``constrained``); None (default): the unconstrained Newton step.
    feedback : PDFeedback, optional
        The plant's PD gains; required with ``torque_map`` (the predicted torque of the
        next command includes its feedback, as in
        :class:`~exo_ilc.control.qp.LiftedQP`).
    margin : float in (0, 1]
        Fraction of the limits the predicted torque may use (with ``torque_map``).
    qp_r : float, optional
        The input weight of the constrained step (default ``r``).
    """

    name = "newton_ilc"

    def __init__(
        self,
        model_for: Callable[[TrialData], LearnedModel],
        q: float = 1.0,
        r: float = 1e-8,
        inner_iterations: int = 8,
        inner_threshold: float = 1e-2,
        max_halvings: int = 4,
        name: str | None = None,
        torque_map: Callable[[TrialData], TorqueMap] | None = None,
        feedback: PDFeedback | None = None,
        margin: float = 0.995,
        qp_r: float | None = None,
    ):
        if not callable(model_for):
            raise ExoIlcInputError("newton_ilc needs a model provider model_for(trial)")
        if name:
            self.name = name
        law = self.name
        self.q = as_number(f"{law} q", q, 0.0, open_lo=True)
        self.r = as_number(f"{law} r", r, 0.0, open_lo=True)
        self.model_for = model_for
        self.inner_iterations = as_integer(
            f"{law} inner_iterations", inner_iterations, 1, MAX_INNER
        )
        self.inner_threshold = as_number(f"{law} inner_threshold", inner_threshold, 0.0)
        self.max_halvings = int(as_number(f"{law} max_halvings", max_halvings, 0, 60))
        if torque_map is not None and feedback is None:
            raise ExoIlcInputError("newton_ilc with torque limits needs the plant's PD feedback")
        margin = as_number(f"{law} margin", margin, 0.0, 1.0, open_lo=True)
        qp_r = self.r if qp_r is None else as_number(f"{law} qp_r", qp_r, 0.0, open_lo=True)
        self.torque_map, self.feedback = torque_map, feedback
        self.margin, self.qp_r = margin, qp_r
        self._qp: LiftedQP | None = None
        self._dt: float | None = None
        self.last_info: dict = {}
        self.last_model: LearnedModel | None = None

    @property
    def constrained(self) -> bool:
        """Whether the step is the limit-aware QP (a torque map was given)."""
        return self.torque_map is not None

    def constrained_step(
        self, lifted: LTVLifted, e: np.ndarray, a: np.ndarray, tmap: TorqueMap | None
    ) -> np.ndarray:
        """The Newton step within the torque limits: one sparse QP (OSQP).

        ``min q ||e - P du||^2 + r ||du||^2`` subject to ``|tau_k + dtau_k| <= margin *
        limit_k`` with P the LTV lifted model (its ``A_k, B_k`` enter as equality rows of
        :class:`~exo_ilc.control.qp.LiftedQP` with ``coupled=True``; no dense
        matrix) and ``dtau_k = Â_k (du_k - Kp dq_k - Kv dv_k) + dtau/dq dq_k + dtau/dqd
        dv_k`` the torque change through the computed-torque map (eq. 9) along the trial.
        Without ``tmap`` it is the unconstrained step (equal to
        :meth:`~exo_ilc.control.ltv.LTVLifted.norm_optimal_step` up to OSQP's accuracy).

        Parameters
        ----------
        lifted : LTVLifted
            The closed loop linearized along the (rebased) trial, state ``(dq, dv)``.
        e : (N, n) array
            Its tracking error (rad).
        a : (N, n) array
            The trial's outer-loop command (rad/s^2) at which ``tmap`` gives the torque.
        tmap : TorqueMap or None

        Returns
        -------
        (N, n) array
            The feedforward change (no step if OSQP did not solve; ``last_info`` says).
        """
        if not isinstance(lifted, LTVLifted) or lifted.m != 2 * lifted.n:
            raise ExoIlcInputError(
                "the constrained Newton step needs an LTV model with (q, qd) state"
            )
        if self.feedback is None:
            raise ExoIlcInputError("the constrained Newton step needs the plant's PD feedback")
        qp = self._qp
        if qp is None or qp.N != lifted.N:
            # dt enters only the decoupled LTI rows, not the coupled ones
            dt = self._dt or 1e-3
            qp = self._qp = LiftedQP(
                self.feedback, dt, lifted.N, q=self.q, r=self.qp_r, coupled=True
            )
        du, info = qp.solve(e, a, tmap, self.margin, state=(lifted.A, lifted.B))
        self.last_info = info
        return du

    def _constrained_update(self, trial: TrialData) -> LearningUpdate:
        tmap = self.torque_map(trial)
        # Rebase the trial on what the actuators applied (as ConstrainedNormOptimal): the
        # command whose computed torque is the applied one, so the model reproduces the
        # trial at that input and the old input is feasible.
        a_eff = effective_command(trial, tmap)
        shift = a_eff - trial.u
        rebased = dataclasses.replace(trial, u=a_eff, u_ff=trial.u_ff + shift)
        self._dt = trial.dt
        model = self.model_for(rebased)
        current, a, tm = model, a_eff, tmap
        u = rebased.u_ff.copy()
        rollouts, qp_iterations, predicted = 0, 0, []
        for i in range(self.inner_iterations):
            step = self.constrained_step(current.lifted, current.error, a, tm)
            qp_iterations += int(self.last_info.get("iterations", 0))
            along = current.trajectory()
            if i + 1 == self.inner_iterations or not self._large(current) or along is None:
                u = u + step
                break
            # Sequential QP on the model: simulate the step, keep it (halved at most
            # max_halvings times) if the model's error decreases, re-linearize the loop and
            # the torque map along the model's new trajectory, solve again.
            norm = float(np.linalg.norm(current.error))
            accepted, first_step = None, step
            for _ in range(self.max_halvings + 1):
                candidate = self._rollout(model, u + step)
                rollouts += 1
                if candidate is not None and float(np.linalg.norm(candidate.error)) < norm:
                    accepted = candidate
                    break
                step = 0.5 * step
            if accepted is None or accepted.trajectory() is None:
                if i == 0:
                    u = u + first_step
                break
            u = u + step
            current = accepted
            q, qd, a = current.trajectory()
            tm = self.torque_map(dataclasses.replace(rebased, q=q, qd=qd, u=a, u_ff=u))
            predicted.append(np.abs(current.error).max(axis=0))
        info = dict(model.info)
        n = trial.n
        if predicted:
            info["model_max_abs_error"] = predicted[-1]
        info["model_rollouts"] = np.full(n, float(rollouts))
        info["qp_iterations"] = np.full(n, float(qp_iterations))
        info["qp_solved"] = np.full(n, float(bool(self.last_info.get("solved", False))))
        return LearningUpdate(u, info, controller=model.controller)

    def _large(self, model: LearnedModel) -> bool:
        return float(np.abs(model.error).max()) > self.inner_threshold

    @staticmethod
    def _rollout(model: LearnedModel, u_ff: np.ndarray) -> LearnedModel | None:
        """The model at ``u_ff``, or None when its rollout leaves the state bound."""
        try:
            return model.predict(u_ff)
        except SimulationDiverged:
            return None

    def update(self, trial: TrialData) -> LearningUpdate:
        """Identify (through the provider), linearize, step; repeat on the model.

        Overrides :meth:`LearningLaw.update`.

        Notes
        -----
        With a torque map (``constrained``) the trial is first rebased on the torques the
        actuators applied (:func:`~exo_ilc.control.torque_limits.effective_command`), the
        model is built along it, and every step is :meth:`constrained_step`; while the
        model's max |e| exceeds ``inner_threshold`` the step is simulated on the model
        (halved until the model's error decreases), the loop and the torque map are
        re-linearized along the model's new trajectory and the QP solved again (at most
        ``inner_iterations`` QPs; no inverse start: the inverse ignores the limits).
        Measured on ``weak_mismatch`` (10 trials, 5 s): one QP per trial swings to 2.05 rad
        max |e| in trials 2-6 before settling at 0.25 rad in trial 8; with the sequential
        QP it settles in trial 3 (0.252 rad, no clipped sample from trial 3).

        Without a torque map: while the error is large the inner solve of ``e(u) = 0`` on
        the model starts from the better (smaller predicted 2-norm of the error) of the
        trial's own feedforward and the model's inverse along the reference
        (:meth:`LearnedModel.inverse`). Newton steps linearized along a trajectory far from
        the reference extrapolate the dynamics over that distance: on masses -20 % (elbow
        3.2 rad off after trial 2, exact identification) eight halved steps stall at 0.4 rad
        on the model and Levenberg-Marquardt adaptation of r does worse (1.0 rad after 20
        rollouts), while the inverse is 2.8e-4 rad from the reference on the model and one
        step from it 1.4e-7 rad (measured; docs/learning-the-patient.md).
        """
        if self.constrained:
            return self._constrained_update(trial)
        model = self.model_for(trial)
        self.last_model = model
        if model.single_step:
            step = model.lifted.norm_optimal_step(model.error, self.q, self.r)
            u = trial.u_ff + model.step_scale * step
            return LearningUpdate(u, dict(model.info), controller=model.controller)
        current = model
        u = trial.u_ff.copy()
        predicted = []
        rollouts = 0
        from_inverse = False
        if self.inner_iterations > 1 and self._large(current):
            u_inv = model.inverse()
            if u_inv is not None:
                candidate = self._rollout(model, u_inv)
                rollouts += 1
                if candidate is not None and np.linalg.norm(candidate.error) < np.linalg.norm(
                    current.error
                ):
                    u, current, from_inverse = np.array(u_inv, float), candidate, True
                    predicted.append(np.abs(current.error).max(axis=0))
        for i in range(self.inner_iterations):
            step = current.lifted.norm_optimal_step(current.error, self.q, self.r)
            if i + 1 == self.inner_iterations or not self._large(current):
                u = u + step
                break
            # Gauss-Newton on the model with a backtracking line search: a full step taken
            # from a trajectory far from the reference can overshoot (the model is
            # nonlinear over radians); halve it until the model's error decreases.
            # A step whose model rollout leaves the state bound counts as no decrease.
            norm = float(np.linalg.norm(current.error))
            trial_model, first_step = None, step
            for _ in range(self.max_halvings + 1):
                candidate = self._rollout(model, u + step)
                rollouts += 1
                if candidate is None:
                    step = 0.5 * step
                    continue
                trial_model = candidate
                if float(np.linalg.norm(candidate.error)) < norm:
                    break
                step = 0.5 * step
            if trial_model is None:  # every step diverged on the model: iterate no further;
                if i == 0:  # the plain (one-step) norm-optimal update, as for small errors
                    u = u + first_step
                break
            u = u + step
            current = trial_model
            predicted.append(np.abs(current.error).max(axis=0))
        info = dict(model.info)
        n = u.shape[1]
        if predicted:  # the model's error at the input before the last step
            info["model_max_abs_error"] = predicted[-1]
        info["model_rollouts"] = np.full(n, float(rollouts))
        info["started_from_model_inverse"] = np.full(n, float(from_inverse))
        return LearningUpdate(u, info, controller=model.controller)

    def predicted_error(self, u_ff):
        """The last learned model's error at ``u_ff`` (a rollout on it) and its spread.

        The spread is a tenth of the largest predicted change of the error where an
        identified arm explains the trials (relative residual in (0, 0.01]: measured 2e-7
        to 7e-7 on a rigid arm with masses +20 %, whose rollouts then predict the next trial
        to 1e-6 of a 0.4 rad change; 0.1-0.8 on the musculoskeletal arm), and the
        whole change otherwise (the prior alone, or an arm that does not explain them).
        Overrides :meth:`LearningLaw.predicted_error`.
        """
        model = self.last_model
        if model is None or model.single_step:
            return None
        at = self._rollout(model, np.asarray(u_ff, float))
        if at is None or not np.all(np.isfinite(at.error)):
            return None
        rel = float(np.max(model.info.get("identification_relative_residual", [np.inf])))
        used = float(np.max(model.info.get("identification_used", [0.0])))
        share = 0.1 if used and 0.0 < rel <= 0.01 else 1.0
        return at.error, share * float(np.abs(at.error - model.error).max())

    def describe(self) -> dict:
        """Name, weights ``q``/``r`` and the inner-iteration limits.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            "name": self.name,
            "q": self.q,
            "r": self.r,
            "inner_iterations": self.inner_iterations,
            "inner_threshold": self.inner_threshold,
            "constrained": self.constrained,
            **({"margin": self.margin, "qp_r": self.qp_r} if self.constrained else {}),
        }
