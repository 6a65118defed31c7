"""Wrappers around any learning law: anti-windup, forgetting, and a torque guard.

Each takes a :class:`~exo_ilc.control.base.LearningLaw` and is one
(:class:`~exo_ilc.control.base.LawWrapper`):

* :class:`AntiWindup` -- no accumulation beyond what the actuators can deliver: the learned
  feedforward is projected onto it along the last trial (``mode="project"``, needs a torque
  map; the sim layer's default) or frozen where the last trial saturated (``mode="freeze"``,
  mask only).
* :class:`Forgetting` -- the drift option: a forgetting factor on the part of the
  feedforward above a cut-off frequency (``mode="high_pass"``, default; with rate 1 a plain
  zero-phase Q filter) or on all of it (``"all"``).
* :class:`TorqueGuard` -- no feedforward over a limit, ever, and optionally a bound on the
  change of feedforward torque between two trials: every update is replaced by the best
  feasible one (:func:`~exo_ilc.control.torque_limits.project_feedforward`), never refused;
  :meth:`TorqueGuard.feasible` is the same projection for a caller that holds a feedforward
  of its own (a session's fallback).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from exo_ilc.checks import to_float
from exo_ilc.control.base import (
    LawWrapper,
    LearningLaw,
    LearningUpdate,
    TrialData,
    as_gain,
    as_number,
)
from exo_ilc.control.torque_limits import (
    TorqueMap,
    hold_saturated_torques,
    project_feedforward,
    project_to_torque_limits,
    saturation_mask,
)
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "AntiWindup",
    "Forgetting",
    "TorqueGuard",
    "ANTI_WINDUP_MODES",
    "FORGETTING_MODES",
]


ANTI_WINDUP_MODES = ("freeze", "project")


class AntiWindup(LawWrapper):
    """Anti-windup around any learning law: no accumulation where the actuators saturated.

    ``mode="freeze"`` (the class default, as it needs no model; conditional integration):
    at every sample and joint whose
    torque was clipped in the last trial, the next feedforward keeps its last value, except
    that a step that moves away from the saturated torque's sign (that unwinds) is let
    through. Chosen because it needs only the trial's saturation mask (any plant, any law,
    no model) and it makes a wound-up input impossible by construction: the learned input
    can only change where the actuators can still act on it.

    ``mode="project"`` (what the sim layer uses when it has the torque map), two steps:

    1. conditional integration in torque coordinates (:func:`hold_saturated_torques`):
       where the last trial's torque was clipped, the part of the inner law's step that asks
       the clipped actuator for more is removed, coupling through Â(q_k) included;
    2. projection of the result onto the set the actuators can deliver along the last trial
       with the *next* trial's limits, ``|Â(q_k) u_ff[k] + n̂(q_k, qd_k)| <= limit``
       (:func:`project_to_torque_limits`, state frozen at the last trial): the learned
       input alone never asks for more torque than there is, so it is bounded by
       construction (``|u_ff| <= ||Â^-1|| (limit + |n̂|)``), and the feedback keeps its own
       authority on top.

    Why both: the projection alone bounds the feedforward but lets it learn, inside that
    bound, where the command (feedforward plus feedback) is clipped. Measured on
    ``fatigue`` (limits falling 3 % a trial, 50 trials): ``norm_optimal``,
    ``inverse_model`` and ``aan_norm_optimal`` grew their elbow feedforward 57, 47 and 27 %
    over trials 25-50 at samples where the shoulder flexion and the elbow were both clipped,
    along the direction Â couples them, with the same tracking error as every other law;
    with step 1 no wrapped law grows over trials 25-50 on ``fatigue`` (largest ratio to trials
    1-10: 1.0). The cost: holding a clipped joint's torque while another joint's step goes
    through asks the clipped joint for a counter-acceleration, so the feedforward's peak in
    rad/s^2 is larger where a joint is clipped (``norm_optimal`` on ``weak_actuators``:
    elbow 113 rad/s^2 at trial 5 against 13.8 with the projection alone, its torque within
    the limits), with the same tracking at trial 50 in 30 of 33 measured cases
    (docs/weak-patients.md). Projecting ``u_ff + u_fb`` of the last trial instead gave a
    transient on ``weak_actuators`` (RMS error 0.17 -> 0.50 rad in trial 2, the last
    trial's large feedback being subtracted from the next feedforward); projecting the
    feedforward alone has none.

    Parameters
    ----------
    inner : LearningLaw
    mode : {"freeze", "project"}
    torque_map : callable, optional
        ``torque_map(trial) -> TorqueMap``; required by ``"project"``, and used by
        ``"freeze"`` to derive the mask from ``trial.tau`` when the trial carries no mask.
    hold : bool
        ``"project"`` only: step 1 (default True); False is the projection alone (the
        earlier behavior, for comparison).
    """

    def __init__(self, inner: LearningLaw, mode: str = "freeze", torque_map=None, hold=True):
        if mode not in ANTI_WINDUP_MODES:
            raise ExoIlcInputError(f"anti-windup mode must be one of {ANTI_WINDUP_MODES}: {mode!r}")
        if mode == "project" and torque_map is None:
            raise ExoIlcInputError("anti-windup mode 'project' needs a torque map")
        super().__init__(inner)
        self.mode, self.torque_map = mode, torque_map
        self.hold = bool(hold)

    def update(self, trial: TrialData) -> LearningUpdate:
        """The wrapped law's next feedforward with anti-windup applied.

        Overrides :meth:`LearningLaw.update`.

        ``project`` removes the part of the step that asks a clipped actuator for more
        (in torque coordinates) and projects the result onto the next trial's torque
        limits; ``freeze``: the samples whose torque was clipped keep this trial's value
        (except steps that unwind the clipping).
        """
        up = self.inner.update(trial)
        u_next = np.array(up.u_ff, dtype=float, copy=True)
        info = dict(up.info)
        if self.mode == "project":
            tmap = self.torque_map(trial)
            mask = getattr(trial, "saturated", None)
            tau = getattr(trial, "tau", None)
            if mask is None and tau is not None:
                mask = saturation_mask(trial, tmap.limit)
            if self.hold and mask is not None and np.any(mask):
                sign = np.sign(tmap.torque(trial.u) if tau is None else tau)
                step = hold_saturated_torques(u_next - trial.u_ff, tmap.A, mask, sign)
                u_next = trial.u_ff + step
            return LearningUpdate(project_to_torque_limits(u_next, tmap), info)
        limit = None
        if getattr(trial, "saturated", None) is None and self.torque_map is not None:
            limit = self.torque_map(trial).limit
        mask = saturation_mask(trial, limit)
        if mask is None:
            return up
        step = u_next - trial.u_ff
        tau = getattr(trial, "tau", None)
        if tau is not None:
            # let through what unwinds: a step of the sign opposite to the clipped torque's
            frozen = mask & (np.sign(step) == np.sign(tau))
        else:
            frozen = mask
        u_next[frozen] = trial.u_ff[frozen]
        info["frozen_samples"] = frozen.sum(axis=0)
        return LearningUpdate(u_next, info)

    def describe(self) -> dict:
        """Name, anti-windup mode and the wrapped law's record.

        Overrides :meth:`LearningLaw.describe`.
        """
        mode = self.mode if self.hold or self.mode != "project" else "project (no hold)"
        return {"name": self.name, "anti_windup": mode, "inner": self.inner.describe()}


FORGETTING_MODES = ("high_pass", "all")


class Forgetting(LawWrapper):
    """A forgetting factor on the learned feedforward: no drift over thousands of trials.

    ``u+ = u_inner+ - rate * H(u_inner+)`` with H the part above ``cutoff_hz``
    (``mode="high_pass"``: ``H(u) = u - Q u``, Q a zero-phase Butterworth low-pass,
    ``filtfilt`` with Gustafsson's edges) or all of it (``mode="all"``: ``H(u) = u``, the
    classic leakage ``u+ = (1 - rate) u_inner+``).

    The high-pass form forgets only what the closed loop cannot follow -- the sample-to-sample
    chatter the sign steps of the paper's law random-walk into -- at ``rate`` per trial, and
    leaves the low-frequency feedforward (what cancels gravity-like disturbances) untouched,
    so it adds no steady-state error; plain leakage biases every sample toward zero.

    Parameters
    ----------
    inner : LearningLaw
    rate : float in (0, 1]
        Fraction forgotten per trial (1 with ``high_pass`` is a plain Q-filter).
    cutoff_hz : float
        Cut-off of Q (``high_pass`` only).
    mode : {"high_pass", "all"}
    order : int
        Butterworth order of Q.
    """

    def __init__(
        self,
        inner: LearningLaw,
        rate: float = 0.05,
        cutoff_hz: float = 20.0,
        mode: str = "high_pass",
        order: int = 2,
    ):
        if mode not in FORGETTING_MODES:
            raise ExoIlcInputError(f"forgetting mode must be one of {FORGETTING_MODES}: {mode!r}")
        self.rate = as_number("forgetting rate", rate, 0.0, 1.0, open_lo=True)
        if mode == "high_pass":
            self.cutoff_hz = as_number("forgetting cutoff_hz", cutoff_hz, 0.0, open_lo=True)
        else:
            self.cutoff_hz = to_float(cutoff_hz, "forgetting cutoff_hz")
        super().__init__(inner)
        self.mode, self.order = mode, int(as_number("forgetting order", order, 1, 20))
        self._ba: dict[float, tuple] = {}

    def high_part(self, u: np.ndarray, dt: float) -> np.ndarray:
        """H(u): u above the cut-off (``high_pass``) or u itself (``all``).

        Parameters
        ----------
        u : (N, n) array
            Feedforward (rad/s^2).
        dt : float
            Sample period (s).
        """
        from scipy.signal import butter, filtfilt  # slow to import: on first use

        if self.mode == "all":
            return u
        nyquist = 0.5 / dt
        if self.cutoff_hz >= nyquist:
            raise ExoIlcInputError(f"forgetting cut-off {self.cutoff_hz} Hz is above Nyquist")
        if dt not in self._ba:
            self._ba[dt] = butter(self.order, self.cutoff_hz / nyquist)
        return u - filtfilt(*self._ba[dt], u, axis=0, method="gust")

    def update(self, trial: TrialData) -> LearningUpdate:
        """The wrapped law's next feedforward u+ with forgetting: ``u+ - rate H(u+)``.

        ``H(u+)`` is the part above the cut-off (``high_pass``) or all of u+ (``all``).

        Overrides :meth:`LearningLaw.update`.
        """
        up = self.inner.update(trial)
        u = np.asarray(up.u_ff, float)
        return LearningUpdate(u - self.rate * self.high_part(u, trial.dt), up.info)

    def describe(self) -> dict:
        """Name, forgetting rate/cut-off/mode and the wrapped law's record.

        Overrides :meth:`LearningLaw.describe`.
        """
        return {
            "name": self.name,
            "forgetting": {"rate": self.rate, "cutoff_hz": self.cutoff_hz, "mode": self.mode},
            "inner": self.inner.describe(),
        }


class TorqueGuard(LawWrapper):
    """No feedforward over a torque limit, and optionally a bound on its change per trial.

    Every update of the wrapped law is replaced by the best feasible one: the projection,
    in the torque metric at every sample, onto the feedforwards whose torque through
    ``limits`` is within the limits and (with ``max_change``) within ``max_change`` N m of
    the torque of the feedforward the last trial ran
    (:func:`~exo_ilc.control.torque_limits.project_feedforward`). An update is never
    refused: where the inner law's update is not finite, the last feedforward takes its
    place before the projection, so a session always has a feedforward to hand out.

    Parameters
    ----------
    inner : LearningLaw
    limits : TorqueMap or callable
        A fixed map, e.g. along the reference with the exoskeleton's effort limits (what a
        session checks ``tau_ff`` against), or ``torque_map(trial) -> TorqueMap`` along the
        trial just run with the next trial's limits (the sim layer's
        ``"trial_torque_map"``).
    max_change : float or (n,) array_like, optional
        Largest change of feedforward torque between two trials, per sample (N m per
        joint, > 0): for gentle changes. None (default): no bound on the change.
    """

    def __init__(
        self,
        inner: LearningLaw,
        limits: TorqueMap | Callable[[TrialData], TorqueMap],
        max_change=None,
    ):
        super().__init__(inner)
        if not (isinstance(limits, TorqueMap) or callable(limits)):
            raise ExoIlcInputError(
                f"torque guard limits must be a TorqueMap or torque_map(trial), got {limits!r}"
            )
        self.limits = limits
        if max_change is not None:
            n = self.n or (np.size(max_change) if isinstance(max_change, list | tuple) else 1)
            max_change = as_gain("torque guard max_change (N m)", max_change, n, 0.0, open_lo=True)
        self.max_change = max_change

    def torque_map(self, trial: TrialData | None = None) -> TorqueMap:
        """The map the feedforward is checked through: the fixed one, or along ``trial``.

        Parameters
        ----------
        trial : TrialData, optional
            The trial just run (needed when ``limits`` is a callable).
        """
        if isinstance(self.limits, TorqueMap):
            return self.limits
        if trial is None:
            raise ExoIlcInputError("the torque guard's limits are along a trial: pass the trial")
        return self.limits(trial)

    def feasible(
        self, u_ff: np.ndarray, previous: np.ndarray | None = None, trial: TrialData | None = None
    ) -> np.ndarray:
        """The feedforward nearest to ``u_ff`` within the limits (and the change bound).

        Parameters
        ----------
        u_ff : (N, n) array
            A feedforward (rad/s^2): a law's update, or one the caller holds.
        previous : (N, n) array, optional
            The feedforward the change is measured from (the last trial's); without it the
            change is not bounded.
        trial : TrialData, optional
            The trial just run (when ``limits`` is a callable).

        Returns
        -------
        (N, n) array
            Equal to ``u_ff`` wherever it was feasible.
        """
        u_ff = np.asarray(u_ff, float)
        if not np.all(np.isfinite(u_ff)):
            if previous is None:
                raise ExoIlcInputError("the torque guard got a non-finite feedforward")
            u_ff = np.where(np.isfinite(u_ff), u_ff, np.asarray(previous, float))
        return project_feedforward(u_ff, self.torque_map(trial), previous, self.max_change)

    def update(self, trial: TrialData) -> LearningUpdate:
        """The wrapped law's next feedforward, made feasible (:meth:`feasible`).

        Overrides :meth:`LearningLaw.update`.

        ``info["guard_projected_samples"]`` counts, per joint, the samples the guard moved.
        """
        up = self.inner.update(trial)
        raw = np.asarray(up.u_ff, float)
        u_next = self.feasible(raw, trial.u_ff, trial)
        info = dict(up.info)
        info["guard_projected_samples"] = (u_next != raw).sum(axis=0)
        return LearningUpdate(u_next, info, up.controller)

    def describe(self) -> dict:
        """Name, the change bound and the wrapped law's record.

        Overrides :meth:`LearningLaw.describe`.
        """
        bound = None if self.max_change is None else self.max_change.tolist()
        return {
            "name": self.name,
            "torque_guard": {"max_change": bound},
            "inner": self.inner.describe(),
        }
