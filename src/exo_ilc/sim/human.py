"""A patient who moves too: voluntary joint torque that learns, forgets, slacks and recovers.

On the nonlinear arm the joint torque is ``tau = clip(v) + tau_patient``: the robot's
computed torque (eq. 9, clipped at its effort limits) plus the patient's own torque. This
module states the patient's side (:class:`Patient`, parameters :class:`PatientParams`, the
``[patient]`` table of a scenario file) and the effort metrics of assist-as-needed training.

The model, per joint j, sample t and trial k (all torques in N m):

* **Need.** ``tau_d(t) = RNEA_patient(q_d, qd_d, qdd_d)``: the torque the reference motion
  needs, from the patient's *true* arm (Pinocchio RNEA), gravity included.
* **Capacity** ``c_k`` in [0, 1], the fraction of that torque the patient can produce
  (strength after stroke varies from trial to trial and over a programme), here linear from
  ``capacity_start`` at trial 1 to ``capacity_end`` at trial ``capacity_trials`` and constant
  after. The patient's torque is limited sample by sample to the direction of the need and
  to that fraction of it, ``0 <= tau_p sgn(tau_d) <= c_k |tau_d|``: they can help up to their
  strength or relax, they do not push against the motion (no co-contraction is modelled).
* **Learning with forgetting** (Emken, Benitez, Sideris, Bobrow, Reinkensmeyer 2007, "Motor
  adaptation as a greedy optimization of error and effort", J. Neurophysiol. 97:3997): the
  motor system chooses the next trial's effort greedily minimising
  ``w e^2 + lambda u^2 + mu (u - u_prev)^2`` under a linear internal model of how effort
  changes error, which gives the trial-to-trial update ``u_{k+1} = f u_k + g e_k`` with
  retention ``f = (w b^2 + mu) / (w b^2 + lambda + mu) < 1`` (forgetting: effort decays when
  there is no error) and gain ``g = w b / (w b^2 + lambda + mu)``. Here, sample by sample::

      tau_p,k+1(t) = clip_k+1( f_k tau_p,k(t) + A_p(q_d(t)) [Ge e_k(t + L) + Gv ed_k(t + L)] )

  The correction goes through the patient's internal model of their own arm, the inertia
  matrix ``A_p`` along the reference (Pinocchio CRBA of the true arm; Shadmehr and
  Mussa-Ivaldi 1994, J. Neurosci. 14:3208: people learn dynamics through an internal model),
  so the gains are per joint in 1/s^2 and 1/s and the learning is decoupled across joints
  whatever the arm. On a robot whose PD loop (eq. 20) has gains Kp, Kv this learning alone
  converges monotonically for ``Ge`` up to about ``1.9 Kp`` when ``Kv = 2 sqrt(Kp)``
  (frequency-domain check ``|f - (Ge + s Gv) / (s^2 + Kv s + Kp)| < 1``); the defaults are half
  the Kp = 100 of the assist-as-needed scenarios. The error is read ``L = lead`` seconds ahead
  (people anticipate a repeated movement), the last sample held.
* **Slacking** (optional; Emken et al. 2007 and Reinkensmeyer, Akoner, Ferris, Gordon 2009,
  "Slacking by the human motor system", IEEE EMBC: the effort term makes a patient lower their
  effort once a robot removes the error). Beyond what the forgetting already does, a slacking
  patient keeps less of their effort the more of the work the robot did in the last trial:
  ``f_k = f (1 - slacking * robot_share_k)`` (our explicit form: the effort weight lambda
  grows with the assistance felt).
* **Trial 1.** ``tau_p,1 = initial_effort * c_1 * tau_d``.

Defaults (the shipped ``paper.toml``): capacity 0, so there is no voluntary torque and every
existing result is unchanged. The values of the assist-as-needed scenarios are in
``scenarios/robustness.toml`` and ``docs/assist-as-needed.md``.

Effort metrics (per joint, N m s): ``effort = int |tau| dt`` by the trapezoidal rule over the
trial's samples; :func:`robot_share` = robot / (robot + patient).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_ilc.dynamics.rigid_body import ArmModel, inverse_dynamics_along
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.torque_map import torque_map_along

__all__ = [
    "PatientParams",
    "Patient",
    "needed_torque",
    "reference_torque_map",
    "patient_from_config",
    "effort",
    "robot_share",
]


def _per_joint(x, n: int, name: str, lo: float = 0.0) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim > 1 or a.size not in (1, n):
        raise ExoIlcInputError(
            f"patient.{name}: expected one number or {n} (one per joint), got {x!r}"
        )
    a = np.broadcast_to(a.reshape(-1), (n,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < lo):
        raise ExoIlcInputError(f"patient.{name}: expected numbers >= {lo}, got {x!r}")
    return a


@dataclass(frozen=True)
class PatientParams:
    """The patient's parameters (the ``[patient]`` table; defaults stated).

    Attributes
    ----------
    capacity_start, capacity_end : float
        Capacity c (fraction of the needed torque the patient can produce, [0, 1]) at trial
        1 and from trial ``capacity_trials`` on; default 0 and 0 (no voluntary torque).
    capacity_trials : int
        Trial at which ``capacity_end`` is reached, linearly from ``capacity_start`` at trial
        1 (default 1: ``capacity_end`` throughout).
    retention : float
        f of Emken et al., in (0, 1]: the fraction of last trial's torque kept (default 0.99,
        close to the retention of the slow adaptation process, 0.992 per trial, of Smith,
        Ghazizadeh, Shadmehr 2006, PLoS Biol. 4:e179).
    error_gain : float or (n,) array
        Ge (1/s^2: rad/s^2 of corrective acceleration per rad of error, through the
        patient's inertia): one for every joint or one per joint (default 50).
    velocity_gain : float or (n,) array
        Gv (1/s), likewise (default 5).
    lead : float
        L (s), how far ahead the patient reads last trial's error (default 0).
    slacking : float
        In [0, 1]: how much less of their effort the patient keeps per unit of robot share
        (default 0: no slacking beyond the forgetting).
    initial_effort : float
        Trial 1's torque as a fraction of the capacity times the need, [0, 1] (default 0.5).
    """

    capacity_start: float = 0.0
    capacity_end: float = 0.0
    capacity_trials: int = 1
    retention: float = 0.99
    error_gain: float | tuple = 50.0
    velocity_gain: float | tuple = 5.0
    lead: float = 0.0
    slacking: float = 0.0
    initial_effort: float = 0.5

    def __post_init__(self):
        for name in ("capacity_start", "capacity_end", "slacking", "initial_effort"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise ExoIlcInputError(f"patient.{name}: {v!r} is outside [0, 1]")
        if not (0.0 < self.retention <= 1.0):
            raise ExoIlcInputError(f"patient.retention: {self.retention!r} is outside (0, 1]")
        if int(self.capacity_trials) < 1:
            raise ExoIlcInputError("patient.capacity_trials: must be >= 1")
        if not (np.isfinite(self.lead) and self.lead >= 0):
            raise ExoIlcInputError(f"patient.lead: must be >= 0 s, got {self.lead!r}")

    @property
    def active(self) -> bool:
        """Whether the patient ever produces torque (a capacity above zero)."""
        return self.capacity_start > 0 or self.capacity_end > 0

    def capacity(self, k: int) -> float:
        """c_k, the patient's capacity in trial k.

        Linear from ``capacity_start`` (trial 1) to ``capacity_end`` (trial
        ``capacity_trials``), then constant; ``capacity_end`` throughout when
        ``capacity_trials`` is 1.

        Parameters
        ----------
        k : int
            Trial number (1-based).
        """
        k_end = int(self.capacity_trials)
        if k_end <= 1:
            return float(self.capacity_end)
        s = min(max((k - 1) / (k_end - 1), 0.0), 1.0)
        return float(self.capacity_start + s * (self.capacity_end - self.capacity_start))


def needed_torque(arm: ArmModel, reference: Reference) -> np.ndarray:
    """tau_d: the joint torque the reference motion needs on ``arm`` (Pinocchio RNEA), (N, n).

    Parameters
    ----------
    arm : ArmModel
    reference : Reference
    """
    return inverse_dynamics_along(arm, reference.q, reference.qd, reference.qdd)


def reference_torque_map(arm: ArmModel, reference: Reference):
    """The ``torque_map`` provider of the assist-as-needed laws, on the controller's model.

    Parameters
    ----------
    arm : ArmModel
        The nominal model of the computed-torque loop (eq. 9).
    reference : Reference

    Returns
    -------
    callable
        ``torque_map(tau)`` -> u (N, n) with ``A(q_d) u + n(q_d, qd_d) = tau`` sample by
        sample: the outer-loop input at which the robot's torque along the reference is tau
        (``torque_map(0)`` is transparency: no robot torque along the motion).
    """
    along = torque_map_along(arm, reference.q, reference.qd, arm.effort_limit)
    A_inv = np.linalg.inv(along.A)
    A_inv = 0.5 * (A_inv + np.transpose(A_inv, (0, 2, 1)))
    nle = along.c

    def torque_map(tau):
        tau = np.asarray(tau, dtype=float)
        if tau.shape != nle.shape:
            raise ExoIlcInputError(f"torque map: expected shape {nle.shape}, got {tau.shape}")
        return np.einsum("kij,kj->ki", A_inv, tau - nle)

    return torque_map


def effort(tau, t) -> np.ndarray:
    """int |tau| dt per joint (trapezoidal rule over the samples), N m s; ``tau`` (N, n).

    Parameters
    ----------
    tau : (N, n) array
        Joint torques (N m).
    t : (N,) array
        Sample times (s).
    """
    return np.trapezoid(np.abs(np.asarray(tau, float)), np.asarray(t, float), axis=0)


def robot_share(robot_effort, patient_effort) -> float:
    """robot / (robot + patient), summed over joints (NaN when both are zero).

    Parameters
    ----------
    robot_effort, patient_effort : (n,) array_like
        Efforts per joint (N m s), as :func:`effort` gives.
    """
    r, p = float(np.sum(robot_effort)), float(np.sum(patient_effort))
    return r / (r + p) if r + p > 0 else float("nan")


@dataclass
class Patient:
    """The patient of :mod:`exo_ilc.sim.human` during one learning run.

    Used by :func:`~exo_ilc.sim.learning.run_learning`: :meth:`start` once (computes the
    need on the plant's true arm), then per trial k :meth:`torque_for` (the torque to apply)
    and :meth:`observe` (what the trial did: the patient learns from it).

    Parameters
    ----------
    params : PatientParams

    Attributes
    ----------
    history : dict of str to list
        Per completed trial: ``capacity``, ``retention`` (f_k used for the next trial),
        ``robot_share``.
    """

    params: PatientParams
    history: dict = field(
        default_factory=lambda: {"capacity": [], "retention": [], "robot_share": []}
    )

    def start(self, plant, reference: Reference) -> None:
        """Bind to a plant (its true arm gives the need) and a reference; reset the state.

        Parameters
        ----------
        plant : Plant
            The plant the patient is attached to.
        reference : Reference
        """
        arm = getattr(plant, "plant", None)
        if not isinstance(arm, ArmModel):
            raise ExoIlcInputError(
                "patient: voluntary torque needs the nonlinear plant (the linearized one has "
                "no torque); set patient capacities to 0 or run plant 'nonlinear'"
            )
        self.reference = reference
        self.need = needed_torque(arm, reference)
        # A(q_d) along the reference, from the one sampler of the arm's terms
        self.inertia = torque_map_along(arm, reference.q, reference.qd, arm.effort_limit).A
        n = reference.n
        p = self.params
        self.ge = _per_joint(p.error_gain, n, "error_gain")
        self.gv = _per_joint(p.velocity_gain, n, "velocity_gain")
        self.shift = int(round(p.lead / reference.dt))
        self._tau = p.initial_effort * p.capacity(1) * self.need
        self._k = 1
        for v in self.history.values():
            v.clear()

    def bounds(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the patient's torque in trial k: between 0 and c_k tau_d.

        Parameters
        ----------
        k : int
            Trial number (1-based).
        """
        lim = self.params.capacity(k) * self.need
        return np.minimum(lim, 0.0), np.maximum(lim, 0.0)

    def torque_for(self, k: int) -> np.ndarray:
        """The patient's torque of trial k (N, n), N m.

        Parameters
        ----------
        k : int
            Trial number (1-based).
        """
        if k != self._k:
            raise ExoIlcInputError(f"patient: torque of trial {k} asked, next is {self._k}")
        return self._tau.copy()

    def _ahead(self, x: np.ndarray) -> np.ndarray:
        s = self.shift
        if s <= 0:
            return x
        return np.concatenate([x[s:], np.repeat(x[-1:], s, axis=0)])

    def observe(self, k: int, data, robot_torque) -> None:
        """Learn from trial k: its data (``e``, ``ed``) and the robot's torque (for slacking).

        Parameters
        ----------
        k : int
            Trial number (1-based).
        data : TrialResult
            The trial's data (``e``, ``ed``).
        robot_torque : (N, n) array
            The robot's torque in the trial (N m).
        """
        p = self.params
        share = robot_share(effort(robot_torque, data.t), effort(self._tau, data.t))
        share = 0.0 if not np.isfinite(share) else share
        f = p.retention * (1.0 - p.slacking * share)
        acc = self.ge * self._ahead(data.e) + self.gv * self._ahead(data.ed)
        nxt = f * self._tau + np.einsum("kij,kj->ki", self.inertia, acc)
        lo, hi = self.bounds(k + 1)
        self._tau = np.clip(nxt, lo, hi)
        self._k = k + 1
        self.history["capacity"].append(p.capacity(k))
        self.history["retention"].append(f)
        self.history["robot_share"].append(share)


def patient_from_config(config: dict) -> Patient | None:
    """The patient of a scenario's ``[patient]`` table, or None when it never produces torque.

    Parameters
    ----------
    config : dict
        The scenario's ``[patient]`` table.
    """
    table = dict(config.get("patient", {}))
    if not table:
        return None
    for key in ("error_gain", "velocity_gain"):
        if key in table:
            table[key] = tuple(table[key])
    params = PatientParams(**table)
    return Patient(params) if params.active else None
