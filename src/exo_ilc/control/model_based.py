"""Model-based ILC laws on a lifted model of the closed loop.

* :class:`NormOptimal` -- Amann-Owens: ``u+ = u + (q P^T P + r I)^-1 q P^T e``.
* :class:`Gradient` -- ``u+ = u + beta P^T e``.
* :class:`InverseModel` -- ``u+ = u + gamma P^-1 e``.

Every law gets its model through one interface, :class:`~exo_ilc.control.ltv.LiftedModel`,
in one of three forms (the ``model`` argument):

* a list of :class:`~exo_ilc.control.lifted.LiftedJoint` -- the per-joint LTI model of the
  linearized closed loop (:func:`~exo_ilc.control.lifted.lifted_closed_loop`); on the
  nonlinear arm it is only nominal, which is the point of trying them there (the lifted
  analysis, :meth:`shifted_step`, applies to this form only);
* a fixed :class:`~exo_ilc.control.ltv.LiftedModel` (e.g. an LTV model);
* a provider ``model_for(trial) -> LiftedModel`` handed in by the sim layer, called after
  every trial (e.g. the patient's arm re-identified and the closed loop re-linearized along
  the trial: :class:`exo_ilc.sim.patient_model.PatientModel`). An object returned with a
  ``lifted`` attribute (a :class:`~exo_ilc.control.newton.LearnedModel`) is unwrapped.
"""

from __future__ import annotations

import numpy as np

from exo_ilc.control.base import LearningUpdate, TrialData, as_gain, as_number
from exo_ilc.control.laws import LinearLaw
from exo_ilc.control.lifted import JointAnalysis, LiftedJoint
from exo_ilc.control.ltv import DecoupledLTI, LiftedModel
from exo_ilc.errors import ExoIlcInputError

__all__ = ["NormOptimal", "Gradient", "InverseModel"]


class _ModelBased(LinearLaw):
    def __init__(self, model, n: int = 3):
        self.models: list[LiftedJoint] | None = None
        self._provider = None
        self._fixed: LiftedModel | None = None
        if isinstance(model, list | tuple) and all(isinstance(m, LiftedJoint) for m in model):
            self.models = list(model)
            self._fixed = DecoupledLTI(self.models)
            self.n = len(self.models)
        elif isinstance(model, LiftedModel):
            self._fixed = model
            self.n = model.n
        elif callable(model):
            self._provider = model
            self.n = n
        else:
            raise ExoIlcInputError(
                f"{self.name}: the model must be a list of LiftedJoint, a LiftedModel or a "
                f"provider model_for(trial), got {type(model).__name__}"
            )

    def _model(self, trial: TrialData) -> LiftedModel:
        """The lifted model for this update (the provider's, if there is one)."""
        if self._provider is not None:
            model = self._provider(trial)
            model = getattr(model, "lifted", model)
            if not isinstance(model, LiftedModel):
                raise ExoIlcInputError(f"{self.name}: the model provider returned no LiftedModel")
        else:
            model = self._fixed
        if trial.n != model.n or trial.t.size != model.N:
            raise ExoIlcInputError(
                f"{self.name}: lifted model is for {model.n} joints x {model.N} "
                f"samples, trial has {trial.n} x {trial.t.size}"
            )
        return model

    def _check(self, trial: TrialData):
        return self._model(trial)

    def _lti(self):
        if self.models is None:
            raise ExoIlcInputError(
                f"{self.name}: the lifted analysis needs the per-joint LTI model"
            )
        return self.models


class NormOptimal(_ModelBased):
    """Norm-optimal ILC (Amann, Owens): minimise ``q ||e+||^2 + r ||u+ - u||^2``.

    ``u+ = u + (q P^T P + r I)^-1 q P^T e`` per joint, solved with a sparse banded
    factorization made once (no N x N matrix). Monotone in the 2-norm for any r > 0 on the
    model.

    Parameters
    ----------
    model : list of LiftedJoint, LiftedModel or callable
        See the module notes. For an LTV model the step is the Riccati recursion
        (:meth:`~exo_ilc.control.ltv.LTVLifted.norm_optimal_step`).
    q, r : float
        Weights (only r/q matters).
    n : int
        Joints (used with a provider only).
    """

    name = "norm_optimal"

    def __init__(self, model, q: float = 1.0, r: float = 1e-6, n: int = 3):
        super().__init__(model, n)
        self.q = as_number(f"{self.name} q", q, 0.0, open_lo=True)
        self.r = as_number(f"{self.name} r", r, 0.0, open_lo=True)
        if self._fixed is not None:  # factorize once
            self._fixed.norm_optimal_step(np.zeros((self._fixed.N, self.n)), self.q, self.r)

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward: ``u + (q P^T P + r I)^-1 q P^T e`` on the lifted model.

        Overrides :meth:`LearningLaw.update`.
        """
        model = self._model(trial)
        return LearningUpdate(trial.u_ff + model.norm_optimal_step(trial.e, self.q, self.r))

    def symbol(self, j, model, dt=1e-3):
        """``m = r / (q |Hq|^2 + r)`` of joint j.

        Overrides :meth:`LinearLaw.symbol`.
        """
        w, _, Hq, _ = model.frequency_response()
        return w, self.r / (self.q * np.abs(Hq) ** 2 + self.r)

    def spectrum(self, j, model, dt=1e-3):
        """rho(M) = ||M||_2 of joint j on the finite trial.

        Overrides :meth:`LinearLaw.spectrum`.

        M = I - f(P_s^T P_s), f(s) = q s / (q s + r), is symmetric with eigenvalues
        r / (q s_i + r) in (0, 1): rho = ||M||_2 = r / (q sigma_min^2 + r) < 1 for every
        finite trial (sigma_min of P_s by Lanczos), while sup |m| = 1 at Nyquist.
        """
        s_min, _ = model.shifted_gram_extremes()
        rho = self.r / (self.q * s_min + self.r)
        gap = self.q * s_min / (self.q * s_min + self.r)
        limit = float(np.abs(self.symbol(j, model, dt)[1]).max())
        return JointAnalysis(rho, gap, rho, gap, limit, "eigenvalues (Lanczos), symmetric M")

    def shifted_step(self, j, model, dt=1e-3):
        """``M = I - (q P_s^T P_s + r I)^-1 q P_s^T P_s`` on joint j's shifted input.

        Overrides :meth:`LinearLaw.shifted_step`.
        """
        n1 = model.N - 1

        def pad(x):
            return np.concatenate([x, [0.0]])

        solve = self._lti()[j].normal_solver(self.q, self.r)

        def M(x):
            u = pad(x)
            return (u - solve(self.q * model.PT(model.P(u))))[:-1]

        M.T = M  # symmetric: (qP'P + r)^-1 qP'P commutes with its transpose
        return M, n1


class Gradient(_ModelBased):
    """Gradient ILC: ``u+ = u + beta P^T e``; monotone for 0 < beta < 2 / sigma_max(P)^2.

    Parameters
    ----------
    model : list of LiftedJoint, LiftedModel or callable
        See the module notes.
    beta : float, (n,) array_like or None
        Step; default ``1 / sup|H|^2`` per joint for the LTI model (sup|H| bounds
        sigma_max(P): the middle of the monotone range), ``1 / sigma_max(P)^2`` (power
        iteration) of every model a provider returns.
    n : int
        Joints (used with a provider only).
    """

    name = "gradient"

    def __init__(self, model, beta=None, n: int = 3):
        super().__init__(model, n)
        self._auto = beta is None
        if beta is None and self.models is not None:
            beta = [1.0 / m.gain_peak() ** 2 for m in self.models]
        elif beta is None and self._fixed is not None:
            beta = 1.0 / self._fixed.gain_peak() ** 2
        self.beta = None if beta is None else as_gain(f"{self.name} beta", beta, self.n)

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward ``u + beta P^T e`` (beta = 1 / sigma_max(P)^2 when automatic).

        Overrides :meth:`LearningLaw.update`.
        """
        model = self._model(trial)
        beta = self.beta
        if beta is None or (self._auto and self._provider is not None):
            beta = np.full(self.n, 1.0 / model.gain_peak() ** 2)
        return LearningUpdate(trial.u_ff + beta * model.PT(trial.e))

    def symbol(self, j, model, dt=1e-3):
        """``m = 1 - beta |Hq|^2`` of joint j.

        Overrides :meth:`LinearLaw.symbol`.
        """
        w, _, Hq, _ = model.frequency_response()
        return w, 1 - self.beta[j] * np.abs(Hq) ** 2

    def spectrum(self, j, model, dt=1e-3):
        """rho(M) = ||M||_2 of joint j on the finite trial.

        Overrides :meth:`LinearLaw.spectrum`.

        M = I - beta P_s^T P_s is symmetric with eigenvalues 1 - beta s_i:
        rho = ||M||_2 = max(1 - beta sigma_min^2, beta sigma_max^2 - 1) (Lanczos).
        """
        s_min, s_max = model.shifted_gram_extremes()
        b = float(self.beta[j])
        gap = min(b * s_min, 2.0 - b * s_max)
        rho = max(1.0 - b * s_min, b * s_max - 1.0)
        limit = float(np.abs(self.symbol(j, model, dt)[1]).max())
        return JointAnalysis(rho, gap, rho, gap, limit, "eigenvalues (Lanczos), symmetric M")

    def shifted_step(self, j, model, dt=1e-3):
        """``M = I - beta P_s^T P_s`` on joint j's shifted input.

        Overrides :meth:`LinearLaw.shifted_step`.
        """
        self._lti()
        b = self.beta[j]

        def M(x):
            u = np.concatenate([x, [0.0]])
            return (u - b * model.PT(model.P(u)))[:-1]

        M.T = M
        return M, model.N - 1


class InverseModel(_ModelBased):
    """Inverse-model ILC: ``u+ = u + gamma P^-1 e``.

    On the model the error shrinks by the factor 1 - gamma per trial.

    P is strictly causal; its shifted inverse (``e[1:]`` -> ``u[:-1]``) is an IIR filter with
    a pole at z = -1 (the sampling zero of the double integrator), so raw inverse steps carry
    Nyquist-frequency content. Wrap it in :class:`QFiltered` for a robust variant.

    Parameters
    ----------
    model : list of LiftedJoint, LiftedModel or callable
        See the module notes.
    gamma : float
        Learning gain in (0, 2).
    n : int
        Joints (used with a provider only).
    """

    name = "inverse_model"

    def __init__(self, model, gamma: float = 0.8, n: int = 3):
        super().__init__(model, n)
        self.gamma = as_number(f"{self.name} gamma", gamma, 0.0, 2.0, open_lo=True, open_hi=True)

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward ``u + gamma P^-1 e`` (the shifted inverse of the lifted model).

        Overrides :meth:`LearningLaw.update`.
        """
        model = self._model(trial)
        return LearningUpdate(trial.u_ff + self.gamma * model.solve_shifted(trial.e))

    def symbol(self, j, model, dt=1e-3):
        """``m = 1 - gamma`` at every frequency.

        Overrides :meth:`LinearLaw.symbol`.
        """
        w = np.linspace(0.0, np.pi, 8192)
        return w, np.full_like(w, 1.0 - self.gamma)

    def spectrum(self, j, model, dt=1e-3):
        """rho(M) = ||M||_2 = |1 - gamma|: M = (1 - gamma) I exactly (on the model).

        Overrides :meth:`LinearLaw.spectrum`.
        """
        rho = abs(1.0 - self.gamma)
        gap = self.gamma if self.gamma <= 1 else 1.0 - rho
        return JointAnalysis(rho, gap, rho, gap, rho, "exact: M = (1 - gamma) I")

    def shifted_step(self, j, model, dt=1e-3):
        """``M = (1 - gamma) I`` on joint j's shifted input.

        Overrides :meth:`LinearLaw.shifted_step`.
        """
        g = self.gamma

        def M(x):
            return (1.0 - g) * x

        M.T = M
        return M, model.N - 1
