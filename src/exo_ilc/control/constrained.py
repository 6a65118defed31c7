"""Norm-optimal ILC within the actuators' torque limits (Freeman & Tan 2013).

* :class:`ConstrainedNormOptimal` -- ``min q ||e+||^2 + r ||u+ - u||^2`` subject to
  ``|tau+_k| <= margin * limit`` with tau+ predicted through the torque map re-linearized
  along the last trial; one sparse QP per trial (:class:`~exo_ilc.control.qp.LiftedQP`),
  whose step is checked against the limits after the solver.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from exo_ilc.control.base import LearningLaw, LearningUpdate, PDFeedback, TrialData, as_number
from exo_ilc.control.qp import LiftedQP
from exo_ilc.control.torque_limits import TorqueMap, effective_command
from exo_ilc.errors import ExoIlcInputError

__all__ = ["ConstrainedNormOptimal"]


class ConstrainedNormOptimal(LearningLaw):
    """Norm-optimal ILC with torque limits, one sparse QP per trial (Freeman & Tan 2013).

    ``u+ = u + du`` with du minimizing ``q ||e+||^2 + r ||du||^2`` on the lifted linearized
    closed loop (e+ = e - P du), subject to the torque of the next trial's command,
    predicted through the computed-torque map along the last trial (re-linearized every
    trial), staying within ``margin`` times the limits. Monotone on the model (du = 0 is
    feasible when the last trial was, so the cost cannot rise); without a torque map it is
    :class:`~exo_ilc.control.laws.NormOptimal`.

    Parameters
    ----------
    feedback : PDFeedback
        The plant's PD feedback (its gains enter the lifted model and the predicted command).
    dt : float
    N : int
        Samples per trial.
    torque_map : callable or None
        ``torque_map(trial) -> TorqueMap`` along the trial just run, with the limits of the
        next trial (from the sim layer, e.g. :class:`exo_ilc.sim.torque_map.ComputedTorqueMap`).
    q, r : float
        Weights.
    margin : float in (0, 1]
        Fraction of the limits the prediction may use (room for the re-linearization error).
        Measured on ``weak_actuators`` (RMS error of trial 5 against the best feasible
        0.03395 rad): 0.98 -> 0.0393 rad (+16 %), 0.995 -> 0.0353 rad (+3.9 %), no clipped
        sample from trial 2 on in either.
    solver : dict, optional
        OSQP settings for :class:`~exo_ilc.control.qp.LiftedQP` (``eps_abs``, ``eps_rel``,
        ``max_iter``, ``polishing``); default its defaults.
    """

    name = "constrained_norm_optimal"

    def __init__(
        self,
        feedback: PDFeedback,
        dt: float,
        N: int,
        torque_map: Callable[[TrialData], TorqueMap] | None = None,
        q: float = 1.0,
        r: float = 1e-5,
        margin: float = 0.995,
        solver: dict | None = None,
    ):
        margin = as_number(f"{self.name} margin", margin, 0.0, 1.0, open_lo=True)
        dt = as_number(f"{self.name} dt", dt, 0.0, open_lo=True)
        self.feedback, self.dt, self.N = feedback, dt, int(N)
        self.torque_map, self.margin = torque_map, margin
        self.n = feedback.kp.size
        settings = dict(solver or {})
        unknown = sorted(set(settings) - {"eps_abs", "eps_rel", "max_iter", "polishing"})
        if unknown:
            raise ExoIlcInputError(f"{self.name} solver: unknown OSQP setting {unknown[0]!r}")
        self.qp = LiftedQP(feedback, dt, N, q=q, r=r, **settings)

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward: the norm-optimal step within the torque limits.

        The predicted torque stays within ``margin`` of the actuator limits (an OSQP problem
        on the lifted model); a solver's step over the limits is solved again tighter and
        what remains over is corrected on the model (:meth:`~exo_ilc.control.qp.LiftedQP.solve`;
        ``info["projected_samples"]`` counts the corrected samples).

        Overrides :meth:`LearningLaw.update`.

        Raises
        ------
        ExoIlcInputError
            When the trial's joints or samples differ from the law's set-up.
        """
        if trial.n != self.n or trial.t.size != self.N:
            raise ExoIlcInputError(
                f"{self.name}: set up for {self.n} joints x {self.N} samples, trial has "
                f"{trial.n} x {trial.t.size}"
            )
        tmap = None if self.torque_map is None else self.torque_map(trial)
        a, u_ff = trial.u, trial.u_ff
        if tmap is not None:
            a_eff = effective_command(trial, tmap)
            u_ff = u_ff + (a_eff - a)
            a = a_eff
        du, info = self.qp.solve(trial.e, a, tmap, self.margin)
        self.last_info = info
        record = {
            "qp_iterations": np.full(self.n, info["iterations"]),
            "projected_samples": info["projected_samples"],
        }
        return LearningUpdate(u_ff + du, record)

    def describe(self) -> dict:
        """Name, weights ``q``/``r``, ``margin`` and whether a torque map is used.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            "name": self.name,
            "q": self.qp.q,
            "r": self.qp.r,
            "margin": self.margin,
            "torque_map": self.torque_map is not None,
        }
