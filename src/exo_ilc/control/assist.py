"""Assist-as-needed (AAN) learning laws: the robot learns only the help the patient needs.

Every other law of exo-ilc drives the tracking error to zero by having the robot do the work.
In rehabilitation that is the opposite of what is wanted once the patient can move: the
paper's own motivation (section 1) is that "the auxiliary level of robot ... will be reduced"
as the patient recovers, and a patient who is assisted too much slacks (Emken, Benitez,
Sideris, Bobrow, Reinkensmeyer 2007, J. Neurophysiol. 97:3997). The laws here keep the error inside
a clinically acceptable *band* and otherwise withdraw:

* :class:`AssistForgetting` -- error-based learning with a forgetting factor and a deadband
  (Emken, Benitez, Reinkensmeyer 2007, J. NeuroEng. Rehabil. 4:8, eq. for the robot's
  controller ``u_R,i+1 = f_R u_R,i + g_R x_i``; Wolbrecht et al. 2008, IEEE TNSRE 16(3):286,
  the same decay term in adaptive assistance)::

      a_{k+1} = f a_k + Gp dz(e_k) + Gd d/dt dz(e_k),    dz(e) = sgn(e) max(|e| - delta, 0)

  with f < 1 and a deadband delta;

* :class:`AssistNormOptimal` -- norm-optimal ILC (Amann, Owens, Rogers 1996) with an
  input-energy weight that adapts to the measured need: it grows while the error stays inside
  the band (the robot withdraws) and shrinks when the error leaves it (the robot steps in)::

      a_{k+1} = argmin  q ||e_{k+1}||^2 + r ||a_{k+1} - a_k||^2 + w_k ||a_{k+1}||^2

"Assistance" ``a`` is the feedforward *relative to transparency*: ``u_ff = u_0 + a`` where
``u_0`` is the outer-loop input at which the robot's computed torque (eq. 9) along the
reference is zero, so that ``a -> 0`` means the robot does no work along the motion (it
stops compensating gravity too). ``u_0`` needs a model of the arm: the simulation layer hands
in a ``torque_map`` provider (``tau -> u`` with ``A(q_d) u + n(q_d, qd_d) = tau``); without one
(the linearized plant has no torque) ``u_0 = 0``.

This module never imports Pinocchio or the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from exo_ilc.control.base import LearningLaw, LearningUpdate, TrialData, as_gain, as_number
from exo_ilc.control.laws import lead
from exo_ilc.control.lifted import LiftedJoint
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "AssistOptions",
    "AssistForgetting",
    "AssistNormOptimal",
    "deadzone",
    "DEFAULT_BAND",
]

#: Default acceptable tracking error (rad): see :class:`AssistOptions`.
DEFAULT_BAND = 0.05


def deadzone(e: np.ndarray, delta) -> np.ndarray:
    """The part of ``e`` beyond ``+-delta``: ``sgn(e) max(|e| - delta, 0)`` (a soft deadband).

    Parameters
    ----------
    e : array
        Errors (rad).
    delta : float or (n,) array_like
        Deadband half-width (rad), >= 0.
    """
    return np.sign(e) * np.maximum(np.abs(e) - delta, 0.0)


@dataclass(frozen=True)
class AssistOptions:
    """What the assist-as-needed laws share.

    Attributes
    ----------
    band : float
        The acceptable tracking error (rad, every joint, every sample); default 0.05 rad
        (about 3 degrees). Why (our choice, not a clinical standard): on the paper's arm
        (upper arm 0.30 m, forearm + hand 0.41 m at 1.60 m) 0.05 rad at the shoulder moves
        the hand by about 3.5 cm, a few centimetres being the scale at which a reaching
        movement still reaches its target; demanding less error makes the robot take over
        movements the patient could make, demanding more lets the movement lose its shape.
        Shown as the band in the figures; the goals of ``docs/assist-as-needed.md`` are stated
        against it.
    deadband : float
        Error (rad) below which the robot does not learn; default 0.4 x band (0.02 rad).
        Where the robot keeps giving assistance ``a``, forgetting and learning balance at
        ``dz(e) = (1 - f) a / Gp``: the error settles a little beyond the deadband, and the
        margin up to ``band`` absorbs that and the transients of the patient's learning.
    initial_assistance : float
        Trial 1's feedforward as a fraction of full assistance, in [0, 1]:
        ``u_1 = u_0 + initial_assistance (q_d'' - u_0)``; 1 (default) means the robot starts
        by doing the whole motion (computed torque of the reference), 0 transparent.
    """

    band: float = DEFAULT_BAND
    deadband: float | None = None
    initial_assistance: float = 1.0

    def __post_init__(self):
        band = as_number("assist band (rad)", self.band, 0.0, open_lo=True)
        dead = 0.4 * band if self.deadband is None else self.deadband
        dead = as_number("assist deadband (rad)", dead, 0.0, band)
        share = as_number("assist initial_assistance", self.initial_assistance, 0.0, 1.0)
        object.__setattr__(self, "band", band)
        object.__setattr__(self, "deadband", dead)
        object.__setattr__(self, "initial_assistance", share)


class _Assist(LearningLaw):
    """Transparency offset, initial input and shared options."""

    def __init__(self, n: int, options: AssistOptions, torque_map: Callable | None = None):
        self.n = int(n)
        self.options = options
        self.torque_map = torque_map
        self._u0 = None

    def transparent(self, shape) -> np.ndarray:
        """u_0: the feedforward at which the robot exerts no torque along the reference.

        Parameters
        ----------
        shape : tuple of int
            (N, n) shape of the feedforward.
        """
        if self._u0 is None or self._u0.shape != tuple(shape):
            if self.torque_map is None:
                self._u0 = np.zeros(shape)
            else:
                u0 = np.asarray(self.torque_map(np.zeros(shape)), float)
                if u0.shape != tuple(shape) or not np.all(np.isfinite(u0)):
                    raise ExoIlcInputError(
                        f"{self.name}: the torque map must return finite values of shape {shape}"
                    )
                self._u0 = u0
        return self._u0

    def initial(self, t, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """First feedforward: the transparent input u_0 plus ``initial_assistance`` toward qdd_ref.

        Overrides :meth:`LearningLaw.initial`.
        """
        qdd_ref = np.asarray(qdd_ref, float)
        u0 = self.transparent(qdd_ref.shape)
        return u0 + self.options.initial_assistance * (qdd_ref - u0)

    def _check(self, trial: TrialData):
        if trial.n != self.n:
            raise ExoIlcInputError(f"{self.name}: law is for {self.n} joints, trial has {trial.n}")

    def describe(self) -> dict:
        o = self.options
        return {
            "name": self.name,
            "band": o.band,
            "deadband": o.deadband,
            "initial_assistance": o.initial_assistance,
            "transparent": self.torque_map is not None,
        }


class AssistForgetting(_Assist):
    """Error-based learning with forgetting and a deadband (Emken, Benitez, Reinkensmeyer 2007).

    ``a_{k+1}[t] = f a_k[t] + Gp dz(e_k)[t+1] + Gd (d/dt dz(e_k))[t+1]`` with
    ``dz(e) = sgn(e) max(|e| - deadband, 0)`` and ``u_ff = u_0 + a`` (module docstring). The
    error is read one sample ahead as in the baselines (:mod:`exo_ilc.control.laws`); the
    derivative of the dead-zoned error is ``numpy.gradient``.

    Every trial the robot forgets ``1 - f`` of its assistance and learns back only the error
    beyond the deadband: a patient who learns (Emken et al. 2007) sees that error, and
    where they have the capacity their effort grows until the error is inside the deadband
    and the robot's assistance decays geometrically; where they do not, the error settles at
    ``deadband + (1 - f) a / Gp`` and the robot keeps giving the rest. For the robot to hand
    the work over, it must forget faster than the patient (f below the patient's retention;
    Emken, Benitez, Reinkensmeyer 2007). With f = 1 and deadband 0 this is the Arimoto
    PD-type law.

    Parameters
    ----------
    gp, gd : float or (n,) array_like
        Learning gains on the dead-zoned error (1/s^2 and 1/s); the registry's defaults are
        the feedback gains Kp, Kv (the PD-type law that converges on eq. 18).
    forgetting : float
        f in (0, 1]: the fraction of last trial's assistance kept (registry default 0.9:
        unneeded assistance halves in about 7 trials; see ``docs/assist-as-needed.md``).
    options : AssistOptions
    torque_map : callable, optional
        ``tau -> u`` (see the module docstring); default none (u_0 = 0).
    """

    name = "aan_forgetting"

    def __init__(
        self,
        gp,
        gd,
        forgetting: float = 0.9,
        options: AssistOptions | None = None,
        torque_map: Callable | None = None,
        n: int = 3,
    ):
        super().__init__(n, options or AssistOptions(), torque_map)
        self.gp = as_gain(f"{self.name} gp", gp, self.n)
        self.gd = as_gain(f"{self.name} gd", gd, self.n)
        self.f = as_number(f"{self.name} forgetting", forgetting, 0.0, 1.0, open_lo=True)

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward: the assistance forgets and learns from the dead-zoned error.

        Around the transparent input u_0, ``a+ = f a + Gp ez[k+1] + Gd ezd[k+1]`` with ``ez``
        the error outside the deadband.

        Overrides :meth:`LearningLaw.update`.
        """
        self._check(trial)
        u0 = self.transparent(trial.u_ff.shape)
        a = trial.u_ff - u0
        ez = deadzone(trial.e, self.options.deadband)
        ezd = np.gradient(ez, trial.t, axis=0)
        a_next = self.f * a + self.gp * lead(ez) + self.gd * lead(ezd)
        return LearningUpdate(u0 + a_next, {"excess": np.abs(ez).max(axis=0)})

    def describe(self) -> dict:
        """The base record plus the gains ``gp``, ``gd`` and the ``forgetting`` factor.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            **super().describe(),
            "gp": self.gp.tolist(),
            "gd": self.gd.tolist(),
            "forgetting": self.f,
        }


class AssistNormOptimal(_Assist):
    """Norm-optimal ILC with an input-energy weight that adapts to the measured need.

    Per joint, with P the lifted model of the PD-closed linearized loop and assistance
    ``a = u_ff - u_0``::

        a_{k+1} = argmin q ||e_k - P (a_{k+1} - a_k)||^2 + r ||a_{k+1} - a_k||^2
                         + w_k ||a_{k+1}||^2
                = a_k + (q P^T P + (r + w_k) I)^-1 (q P^T e_k - w_k a_k)

    (the first term predicts the next error on the model, Amann, Owens, Rogers 1996). The
    energy weight is ``w_k = omega_k q |P|^2`` with ``|P|`` the peak gain of the joint's
    loop (so ``omega = 1`` halves the assistance the error asks for at low frequencies), and
    ``omega`` follows the measured need (cf. the assistance decay of Wolbrecht et al. 2008):

    * ``max |e_k| <= deadband``: ``omega <- max(omega, omega_min) * growth`` (withdraw);
    * ``max |e_k| > band``: ``omega <- omega * shrink`` (help), 0 below ``omega_min``;
    * in between: unchanged. Capped at ``omega_max``.

    Parameters
    ----------
    models : list of LiftedJoint
        One per joint (:func:`~exo_ilc.control.lifted.lifted_closed_loop`).
    q, r : float
        Tracking and change weights as in :class:`~exo_ilc.control.model_based.NormOptimal`.
    growth : float
        > 1, factor per trial inside the deadband (default 1.3).
    shrink : float
        In [0, 1), factor per trial outside the band (default 0.5).
    omega_min, omega_max : float
        Where withdrawal starts and its cap (defaults 0.01, 100).
    options : AssistOptions
    torque_map : callable, optional

    Notes
    -----
    Stateful: ``omega`` per joint carries from trial to trial (``info["omega"]``); a new
    run needs a new law (:func:`exo_ilc.control.registry.make_law` builds one).
    """

    name = "aan_norm_optimal"

    def __init__(
        self,
        models: list[LiftedJoint],
        q: float = 1.0,
        r: float = 1e-10,
        growth: float = 1.3,
        shrink: float = 0.5,
        omega_min: float = 0.01,
        omega_max: float = 100.0,
        options: AssistOptions | None = None,
        torque_map: Callable | None = None,
    ):
        super().__init__(len(models), options or AssistOptions(), torque_map)
        self.models = list(models)
        law = self.name
        self.q = as_number(f"{law} q", q, 0.0, open_lo=True)
        self.r = as_number(f"{law} r", r, 0.0, open_lo=True)
        self.growth = as_number(f"{law} growth", growth, 1.0, open_lo=True)
        self.shrink = as_number(f"{law} shrink", shrink, 0.0, 1.0, open_hi=True)
        self.omega_min = as_number(f"{law} omega_min", omega_min, 0.0, open_lo=True)
        self.omega_max = as_number(f"{law} omega_max", omega_max, self.omega_min)
        self.scale = []
        for m in self.models:
            peak = m.gain_peak()
            if not np.isfinite(peak):
                raise ExoIlcInputError(f"{self.name}: a joint's loop has unbounded gain (Kp = 0?)")
            self.scale.append(self.q * peak**2)
        self.omega = np.zeros(self.n)
        self._solvers: dict = {}

    def _solver(self, j: int, w: float):
        key = (j, w)
        if key not in self._solvers:
            if len(self._solvers) > 64:
                self._solvers.clear()
            self._solvers[key] = self.models[j].normal_solver(self.q, self.r + w)
        return self._solvers[key]

    def weight(self, j: int) -> float:
        """The energy weight w of joint j for the next update.

        Parameters
        ----------
        j : int
            Joint index (0-based).
        """
        return float(self.omega[j] * self.scale[j])

    def adapt(self, max_abs_error: np.ndarray) -> None:
        """Update omega per joint from the last trial's max |e| (rules in the class docstring).

        Parameters
        ----------
        max_abs_error : (n,) array
            Max |e| per joint of the last trial (rad).
        """
        o = self.options
        for j, err in enumerate(np.asarray(max_abs_error, float)):
            if err <= o.deadband:
                self.omega[j] = min(
                    max(self.omega[j], self.omega_min) * self.growth, self.omega_max
                )
            elif err > o.band:
                self.omega[j] *= self.shrink
                if self.omega[j] < self.omega_min:
                    self.omega[j] = 0.0

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward: per joint, the assistance-weighted norm-optimal step.

        The step is taken on the joint's lifted model with the energy weight omega adapted
        from this trial's max |e|.

        Overrides :meth:`LearningLaw.update`.

        Raises
        ------
        ExoIlcInputError
            When the trial's sample count differs from the lifted model's.
        """
        self._check(trial)
        if trial.t.size != self.models[0].N:
            raise ExoIlcInputError(
                f"{self.name}: lifted model is for {self.models[0].N} samples, trial has "
                f"{trial.t.size}"
            )
        u0 = self.transparent(trial.u_ff.shape)
        a = trial.u_ff - u0
        e = trial.e
        self.adapt(np.abs(e).max(axis=0))
        a_next = a.copy()
        for j, m in enumerate(self.models):
            w = self.weight(j)
            a_next[:, j] += self._solver(j, w)(self.q * m.PT(e[:, j]) - w * a[:, j])
        return LearningUpdate(u0 + a_next, {"omega": self.omega.copy()})

    def describe(self) -> dict:
        """The base record plus the weights ``q``, ``r`` and the omega adaptation rules.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            **super().describe(),
            "q": self.q,
            "r": self.r,
            "growth": self.growth,
            "shrink": self.shrink,
            "omega_min": self.omega_min,
            "omega_max": self.omega_max,
        }
