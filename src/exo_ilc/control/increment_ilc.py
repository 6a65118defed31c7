"""Learning an unknown patient: norm-optimal steps on its increment, fitted from the trials.

:class:`IncrementILC` makes no assumption about the patient's structure (rigid arm, muscles,
shoulder girdle, passive moments, tone): after every trial it refits the patient's
*increment* -- the map from a change of motion to the change of the torque the exoskeleton
had to apply, ``d tau = M(t) d qdd + C(t) d qd + K(t) d q`` (eq. I1 of
:mod:`exo_ilc.control.increment`) -- from the differences between the trials so far, combines
it with the exoskeleton's own computed-torque + PD controller (known exactly, linearized
along the trial by the sim layer) into the lifted LTV map from a feedforward change to a
position change (eq. I2), and takes the norm-optimal step of Amann, Owens & Rogers (1996) on
that map,

    du = argmin |e - G du|^2 + r |du|^2,    r = rho * dt / mean(Kp)^2,

r scaled by the sample time (so the step does not change with the sampling) and by the inner
loop's static gain ``1/Kp`` (so rho means the same whatever the gains). Before the first pair
the increment is the nominal arm's own (the first step is the nominal closed loop's).

A step that made the error worse (2-norm of the error over the trial, against the best trial
so far) is not followed: the next step starts from the best trial's feedforward with half
the scale; a step that made it better doubles the scale back towards one. Every later
proposal differs from every earlier one, so a refused or repeated trial is never a dead end.

The law never imports Pinocchio: ``linearize(q, qd, a)`` is a provider of the sim layer
returning the controller's computed-torque map along a trajectory
(:class:`~exo_ilc.control.torque_limits.TorqueMap` with its state derivatives).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from exo_ilc.control.base import LearningLaw, LearningUpdate, PDFeedback, TrialData
from exo_ilc.control.increment import (
    IncrementEstimator,
    blended,
    increment_closed_loop,
    stable_closed_loop,
)
from exo_ilc.control.secant import SecantLifted, secant_pairs
from exo_ilc.control.torque_limits import TorqueMap
from exo_ilc.errors import ExoIlcInputError, UpdateRefused

__all__ = ["IncrementILC", "PatientILC"]


class IncrementILC(LearningLaw):
    """Norm-optimal ILC on the patient's increment estimated from the trials.

    Parameters
    ----------
    linearize : callable
        ``linearize(q, qd, a) -> TorqueMap``: the controller's nominal computed torque
        ``A(q) a + n(q, qd)`` along a trajectory with its derivatives ``dq, dv`` at ``a``
        (the sim layer's ``"linearize"`` provider).
    feedback : PDFeedback
        The exoskeleton's PD gains.
    dt : float
        Sample time (s).
    n_samples : int
        Samples per trial.
    rho : float
        Dimensionless regularisation of the step (``r = rho dt / mean(Kp)^2``).
    knots, prior_weight, smoothness, forgetting, cutoff :
        Of the estimator (:class:`~exo_ilc.control.increment.IncrementEstimator`).
    history : callable, optional
        ``history() -> list[TrialData]``: trials already run (a session's stored trials),
        replayed into the estimator and the step scale before the first update.
    name : str, optional
    """

    name = "increment_ilc"

    def __init__(
        self,
        linearize: Callable[[np.ndarray, np.ndarray, np.ndarray], TorqueMap],
        feedback: PDFeedback,
        dt: float,
        n_samples: int,
        rho: float = 3e-3,
        knots: int = 5,
        prior_weight: float = 1e-3,
        smoothness: float = 1e-3,
        forgetting: float = 1.0,
        cutoff: float | None = None,
        history: Callable[[], list[TrialData]] | None = None,
        name: str | None = None,
        secant_pairs: int = 1,
    ):
        if not callable(linearize):
            raise ExoIlcInputError("increment_ilc needs the controller's linearization provider")
        if name:
            self.name = name
        self.linearize, self.feedback = linearize, feedback
        self.dt, self.N = float(dt), int(n_samples)
        self.n = int(np.size(feedback.kp))
        self.rho = float(rho)
        self._estimator_args = (knots, prior_weight, smoothness, cutoff, forgetting)
        self.estimator = IncrementEstimator(self.N, self.n, self.dt, *self._estimator_args)
        self._history = history
        self.secant_pairs = int(secant_pairs)
        self._inputs: list[np.ndarray] = []
        self._errors: list[np.ndarray] = []
        self._best: tuple[float, np.ndarray] | None = None  # (|e|_2, u_ff) of the best trial
        self.scale = 1.0
        self.fit_weight = 1.0
        self.stable_weight = 1.0
        self._lifted = None
        self._last = None
        self.last_error: np.ndarray | None = None
        self.last_info: dict = {}

    @property
    def r(self) -> float:
        """The step's input weight, ``rho dt / mean(Kp)^2`` (follows the trials' grid)."""
        return self.rho * self.dt / float(np.mean(np.asarray(self.feedback.kp, float))) ** 2

    # ------------------------------------------------------------------ state
    def _torque(self, trial: TrialData) -> np.ndarray:
        if trial.tau is not None:
            return trial.tau
        return self.linearize(trial.q, trial.qd, trial.u).torque(trial.u)

    def _observe(self, trial: TrialData) -> tuple[np.ndarray, float]:
        """Add a trial to the fit and the step-scale state: (u_ff to step from, scale)."""
        tau = self._torque(trial)
        self.estimator.add(trial.q, trial.qd, trial.qdd, tau)
        self.last_error = np.array(trial.e, float)
        if self.secant_pairs:
            keep = self.secant_pairs + 1
            self._inputs = [*self._inputs[-keep + 1 :], np.array(trial.u_ff, float)]
            self._errors = [*self._errors[-keep + 1 :], np.array(trial.e, float)]
        norm = float(np.linalg.norm(trial.e))
        if self._best is None or norm <= self._best[0]:
            if self._best is not None:
                self.scale = min(1.0, 2.0 * self.scale)
            self._best = (norm, np.array(trial.u_ff, float))
            return trial.u_ff, self.scale
        self.scale *= 0.5
        return self._best[1], self.scale

    def _replay(self) -> None:
        history, self._history = self._history, None
        for past in history() if history is not None else []:
            self._observe(past)

    # ------------------------------------------------------------------ the step
    def model(self, trial: TrialData):
        """The lifted LTV model (eq. I2) along ``trial`` from the current estimate.

        Parameters
        ----------
        trial : TrialData

        Returns
        -------
        tuple
            ``(LTVLifted, Increment)``.
        """
        return self._model(self._parts(trial))

    def _model(self, parts):
        ctrl, nominal, t_q, t_v = parts
        prior = (nominal.A, nominal.dv, nominal.dq)
        fitted = self.estimator.fit(prior)
        lifted, kept, self.stable_weight = stable_closed_loop(
            fitted, prior, ctrl.A, t_q, t_v, self.dt, nominal.A
        )
        return lifted, kept

    def _step(self, trial: TrialData):
        """The step on the fitted increment; drawn towards the prior while it blows up.

        The Riccati recursion of a closed loop far from stable overflows, and a model
        unstable over the trial predicts a response to its own step that grows without
        bound: the estimate is then blended with the prior (halving its weight, at most
        eight times; the prior's loop is the nominal PD's, stable).
        """
        parts = self._parts(trial)  # the controller and nominal arm along the trial, once
        lifted, fitted = self._model(parts)
        # the step answers the measured error itself: filtering it too (tried at the
        # pre-filter's 10 Hz with encoder noise) left 5e-3 rad where it reached 5.6e-4
        error = trial.e
        if self.secant_pairs and len(self._inputs) > 1:
            U, D = secant_pairs(self._inputs, self._errors, self.secant_pairs)
            if U:
                lifted = SecantLifted(lifted, U, D, cg_iterations=30)
        ctrl, nominal, t_q, t_v = parts
        prior = (nominal.A, nominal.dv, nominal.dq)
        weight = 1.0
        for _ in range(9):
            try:
                with np.errstate(all="ignore"):
                    step = lifted.norm_optimal_step(error, 1.0, self.r)
                    ok = np.all(np.isfinite(step))
                    moved = lifted.P(step) if ok else None
                    a = float(np.abs(step).max()) if ok else 0.0
                    probe = lifted.P(np.full_like(step, a)) if ok else None
                # a model whose response to its own step, or to a constant input as large,
                # grows beyond what a free double integrator would do over the trial (an
                # unstable estimate) predicts nothing: not used
                T = self.N * self.dt
                bound = 100.0 * float(np.abs(error).max()) + 1e-9
                if moved is not None and np.all(np.isfinite(moved)) and np.all(np.isfinite(probe)):
                    if (
                        float(np.abs(moved).max()) <= bound
                        and float(np.abs(probe).max()) <= 10.0 * a * T * T + 1e-9
                    ):
                        self.fit_weight = weight
                        self._lifted = lifted
                        return step, fitted
            except (np.linalg.LinAlgError, ExoIlcInputError):
                pass
            weight *= 0.5 if weight > 1 / 128 else 0.0
            inc = blended(fitted, prior, weight)
            lifted = increment_closed_loop(inc, ctrl.A, t_q, t_v, self.dt, nominal.A)
        raise UpdateRefused("the step on the patient's increment is not finite")

    def _parts(self, trial: TrialData):
        kp = np.diag(np.broadcast_to(np.asarray(self.feedback.kp, float), (self.n,)))
        kv = np.diag(np.broadcast_to(np.asarray(self.feedback.kv, float), (self.n,)))
        ctrl = self.linearize(trial.q, trial.qd, trial.u)
        nominal = self.linearize(trial.q, trial.qd, trial.qdd)
        return ctrl, nominal, ctrl.dq - ctrl.A @ kp, ctrl.dv - ctrl.A @ kv

    def update(self, trial: TrialData) -> LearningUpdate:
        """Refit the increment with this trial, relinearize along it, take the step.

        Overrides :meth:`LearningLaw.update`.

        Raises
        ------
        UpdateRefused
            When an intermediate is not finite (the trial is kept out of the fit).
        """
        if trial.n != self.n:
            raise ExoIlcInputError(f"increment_ilc: a trial of {trial.n} joints, expected {self.n}")
        if trial.t.size != self.N and self.estimator.k == 0:
            # the run's trials are on another grid than the context said: start on theirs
            self.N, self.dt = trial.t.size, float(trial.t[1] - trial.t[0])
            self.estimator = IncrementEstimator(self.N, self.n, self.dt, *self._estimator_args)
        elif trial.t.size != self.N:
            raise ExoIlcInputError(
                f"increment_ilc: a trial of {trial.t.size} samples, expected {self.N}"
            )
        self._replay()
        for name in ("q", "qd", "qdd", "u", "u_ff"):
            x = getattr(trial, name)
            if not np.all(np.isfinite(x)):
                k = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
                raise UpdateRefused(f"the trial's {name} is not finite at sample {k}")
        base, scale = self._observe(trial)
        with np.errstate(all="ignore"):
            try:
                step, inc = self._step(trial)
            except (np.linalg.LinAlgError, ExoIlcInputError) as err:
                raise UpdateRefused(f"the patient's increment gave no model ({err})") from None
        if not np.all(np.isfinite(step)):
            raise UpdateRefused("the step on the patient's increment is not finite")
        u = np.asarray(base, float) + scale * step
        self._last = (self._lifted, np.array(trial.e, float), np.array(trial.u_ff, float))
        n = self.n
        info = {
            "increment_pairs": np.full(n, float(inc.pairs)),
            "increment_residual": np.full(n, inc.residual),
            "step_scale": np.full(n, scale),
            "fit_weight": np.full(n, self.fit_weight),
            "stable_weight": np.full(n, self.stable_weight),
            "from_best_trial": np.full(n, float(base is not trial.u_ff)),
        }
        self.last_info = info
        return LearningUpdate(u, info)

    def predicted_error(self, u_ff):
        """``e - G (u_ff - u_ff_last)`` on the last lifted model; spread 75 % of the change.

        Measured on the musculoskeletal arm: the increment model predicts the change of the
        error between trials to 20-75 % (relative 2-norm). Overrides
        :meth:`LearningLaw.predicted_error`.

        Parameters
        ----------
        u_ff : (N, n) array
            A feedforward (rad/s^2).
        """
        if self._last is None:
            return None
        lifted, e, u_last = self._last
        expected = e - lifted.P(np.asarray(u_ff, float) - u_last)
        if not np.all(np.isfinite(expected)):
            return None
        return expected, 0.75 * float(np.abs(expected - e).max())

    def describe(self) -> dict:
        """Name, regularisation and the estimator's settings.

        Overrides :meth:`LearningLaw.describe`.
        """
        est = self.estimator
        return {
            "name": self.name,
            "rho": self.rho,
            "r": self.r,
            "knots": est.knots,
            "prior_weight": est.prior_weight,
            "smoothness": est.smoothness,
            "forgetting": est.forgetting,
            "cutoff": est.cutoff,
        }


class PatientILC(LearningLaw):
    """The rigid identification where it explains the patient, the increment where not.

    Every trial goes to both laws. The step taken is :class:`~exo_ilc.control.newton.
    NewtonILC`'s (the patient's arm identified as a rigid body, Gauss-Newton on it) while
    that identification explains how the trials differ -- its relative residual at most
    ``rigid_residual`` (measured: below 0.12 for rigid arms with masses up to x2, 0.3-0.9 on
    the musculoskeletal arm) -- and :class:`IncrementILC`'s otherwise. The first update
    (no pair of trials yet) is Newton's: both are the nominal model then, and only Newton
    iterates on the nonlinear arm. Once the rigid identification fails to explain a pair of
    trials it is no longer consulted in this run (a session's law, rebuilt for every trial,
    consults it again once per trial).

    Parameters
    ----------
    newton : LearningLaw or callable
        The Newton-type law (its update's info carries ``identification_relative_residual``),
        or a function that builds it (called at the first update that needs it).
    increment : IncrementILC
    rigid_residual : float
    name : str, optional
    memory : callable, optional
        ``memory() -> list of dict``: the diagnostics of this law's earlier updates (a
        session's records); one that took the increment's step after a pair of trials
        means the rigid identification is not consulted again.
    prediction : callable, optional
        ``prediction() -> (e, spread) or None``: what was predicted for the trial being
        learned from (a session's stored prediction); without it the law keeps its own.
        A rigid step whose prediction missed the trial by more than half of the change it
        predicted ends the rigid steps for the rest of the run.
    """

    @property
    def newton(self) -> LearningLaw:
        """The Newton-type law (built on first use)."""
        if not isinstance(self._newton, LearningLaw):
            self._newton = self._newton()
        return self._newton

    name = "patient_ilc"

    def __init__(
        self,
        newton,
        increment: IncrementILC,
        rigid_residual: float = 0.2,
        name: str | None = None,
        memory: Callable[[], list[dict]] | None = None,
        prediction: Callable[[], tuple | None] | None = None,
    ):
        if name:
            self.name = name
        self._newton, self.increment = newton, increment
        self._prediction = prediction
        self._pending = None  # (expected error, the trial's error) of the last rigid step
        self.rigid_residual = float(rigid_residual)
        self.n = increment.n
        self.rigid_trusted = True
        self._memory = memory() if memory is not None else []
        for past in self._memory:
            if past.get("rigid_step") == 0.0 and past.get("increment_pairs", 0.0) >= 1.0:
                self.rigid_trusted = False  # an earlier update of this run left it behind
        self._stepped: LearningLaw | None = None
        self._first, self._e = True, None

    def update(self, trial: TrialData) -> LearningUpdate:
        """Both laws see the trial; the step is the one whose model explains the patient.

        Overrides :meth:`LearningLaw.update`.
        """
        rigid = None
        if self.rigid_trusted and self._rigid_mispredicted(trial):
            self.rigid_trusted = False
        if self.rigid_trusted:
            try:
                with np.errstate(all="ignore"):
                    rigid = self.newton.update(trial)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError, UpdateRefused):
                rigid = None
        rel = np.inf
        if rigid is not None and np.all(np.isfinite(rigid.u_ff)):
            rel = float(np.max(rigid.info.get("identification_relative_residual", [np.inf])))
        inc = self.increment.update(trial)
        pairs = float(inc.info["increment_pairs"][0])
        use_rigid = rigid is not None and np.all(np.isfinite(rigid.u_ff))
        # the rigid arm explains the trials: its relative residual at most rigid_residual,
        # or the identification's own test passes (an arm explains how the trials differ
        # better than the prior; encoder noise keeps the residual itself high: 0.75 at
        # sigma 1e-4 rad, where the musculoskeletal arm fails the test at 0.39-3)
        used = rigid is not None and float(np.max(rigid.info.get("identification_used", [0])))
        explains = rel <= self.rigid_residual or bool(used)
        use_rigid = use_rigid and (pairs < 1 or explains)
        if pairs >= 1 and not use_rigid:
            self.rigid_trusted = False  # for the rest of the run: the increment's steps
        chosen = rigid if use_rigid else inc
        self._stepped = self.newton if use_rigid else self.increment
        self._first, self._e = pairs < 1, np.array(trial.e, float)
        info = dict(inc.info)
        info["rigid_identification_residual"] = np.full(self.n, rel)
        info["rigid_step"] = np.full(self.n, float(use_rigid))
        self._pending = None
        if use_rigid and pairs >= 1 and self._prediction is None:
            expected = self.newton.predicted_error(chosen.u_ff)
            self._pending = None if expected is None else expected[0]
        self._memory = [*self._memory, {k: float(v[0]) for k, v in info.items()}]
        return LearningUpdate(chosen.u_ff, info, controller=None)

    def _rigid_mispredicted(self, trial: TrialData) -> bool:
        """Whether the last rigid step's prediction missed this trial by over half its change.

        The prediction is the session's stored one (``prediction``) or the one this law made;
        only a rigid step taken after a pair of trials is judged (the first step is the
        nominal arm's for both models). The departure is measured against the change the
        step was predicted to make (encoder noise does not make it large: a 0.38 rad change
        predicted to 0.012 rad at sigma 1e-4 rad).
        """
        last = self._memory[-1] if self._memory else {}
        if not (last.get("rigid_step") == 1.0 and last.get("increment_pairs", 0.0) >= 1.0):
            return False
        if self._prediction is not None:
            stored = self._prediction()
            expected = None if stored is None else stored[0]
        else:
            expected = self._pending
        if expected is None or np.shape(expected) != trial.e.shape:
            return False
        self.increment._replay()  # the previous trial's error, also in a rebuilt law
        before = self.increment.last_error
        if before is None or before.shape != trial.e.shape:
            return False
        departure = float(np.abs(trial.e - expected).max())
        change = max(float(np.abs(expected - before).max()), 1e-12)
        return departure > 0.5 * change

    def predicted_error(self, u_ff):
        """The expectation of the law whose step was taken (Newton's or the increment's).

        Overrides :meth:`LearningLaw.predicted_error`.
        """
        if self._stepped is None:
            return None
        out = self._stepped.predicted_error(u_ff)
        if out is None or not self._first:
            return out
        # after one trial both models are the nominal arm's: any departure up to the whole
        # predicted change is normal
        return out[0], max(out[1], float(np.abs(out[0] - self._e).max()))

    def describe(self) -> dict:
        """Both laws' settings and the threshold.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            "name": self.name,
            "rigid_residual": self.rigid_residual,
            "newton": self._newton.describe() if isinstance(self._newton, LearningLaw) else {},
            "increment": self.increment.describe(),
        }
