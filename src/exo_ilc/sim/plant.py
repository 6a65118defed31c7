"""What every plant is: the :class:`Plant` interface, its :class:`TrialResult`, the state bound.

A plant runs one trial of a sampled-data loop with sample time dt: at every sample t_k the
PD feedback is computed from the measured state and, with the learned feedforward u_ff[k]
and the disturbance eta(t_k), held over [t_k, t_k+1) (zero-order hold). The plants are
:class:`~exo_ilc.sim.linearized.LinearizedPlant` (eq. 18) and
:class:`~exo_ilc.sim.nonlinear.NonlinearPlant` (the URDF arm under computed torque, eq. 9).
This module also holds what they share: the checks of a trial's inputs, its initial state,
the first sample out of bounds and the error that names it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.disturbance import Disturbance
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged
from exo_ilc.reference import Reference

__all__ = [
    "PlantSpec",
    "register_plant",
    "REGISTERED",
    "StateBound",
    "TrialResult",
    "Plant",
    "initial_state",
    "check_trial_inputs",
    "first_violation",
    "diverged",
]


@dataclass(frozen=True)
class StateBound:
    """Bounds a trial's state must stay within; beyond them the trial stops.

    Attributes
    ----------
    max_abs_q : float
        rad (default 20: several turns, never reached by a sane motion).
    max_abs_qd : float
        rad/s.
    """

    max_abs_q: float = 20.0
    max_abs_qd: float = 200.0


@dataclass(frozen=True)
class TrialResult:
    """One trial's data plus what only a plant knows.

    Attributes
    ----------
    data : TrialData
    torque : (N, n) array or None
        Joint torques v (nonlinear plant only).
    saturated_samples : int
        Samples at which a torque was clipped at the effort limit.
    saturated_mask : (N, n) bool array or None
        Where the torque was clipped, per sample and joint (nonlinear plant only).
    """

    data: TrialData
    torque: np.ndarray | None = None
    saturated_samples: int = 0
    saturated_mask: np.ndarray | None = None


def initial_state(reference: Reference, x0) -> tuple[np.ndarray, np.ndarray]:
    """The initial state of a trial: ``x0`` checked, or the reference's first sample.

    Parameters
    ----------
    reference : Reference
    x0 : (q0, qd0) or None
        Two arrays of shape (n,); None: the reference's (assumption A3, eq. 16).

    Returns
    -------
    q0, qd0 : (n,) arrays
    """
    if x0 is None:
        return reference.q[0].copy(), reference.qd[0].copy()
    q0, qd0 = (np.asarray(x, dtype=float) for x in x0)
    if q0.shape != (reference.n,) or qd0.shape != (reference.n,):
        raise ExoIlcInputError(f"initial state must be two arrays of shape ({reference.n},)")
    return q0, qd0


def check_trial_inputs(
    plant_n: int, u_ff, reference: Reference, feedback: PDFeedback, eta
) -> np.ndarray:
    """The feedforward of one trial as a float array, after checking a trial's inputs.

    Parameters
    ----------
    plant_n : int
        The plant's number of joints.
    u_ff : (N, n) array_like
        Feedforward.
    reference : Reference
    feedback : PDFeedback
    eta : (N, n) array or None
        Disturbance samples, when given.

    Returns
    -------
    (N, n) array

    Raises
    ------
    ExoIlcInputError
        Naming what does not fit: joints, shape, NaN/Inf, gains.
    """
    u_ff = np.asarray(u_ff, dtype=float)
    if reference.n != plant_n:
        raise ExoIlcInputError(f"reference has {reference.n} joints, the plant {plant_n}")
    if u_ff.shape != reference.q.shape:
        raise ExoIlcInputError(f"feedforward must have shape {reference.q.shape}, got {u_ff.shape}")
    if not np.all(np.isfinite(u_ff)):
        raise ExoIlcInputError("feedforward contains NaN or Inf")
    if feedback.kp.shape != (plant_n,):
        raise ExoIlcInputError(f"feedback gains are for {feedback.kp.size} joints, need {plant_n}")
    if eta is not None and np.shape(eta) != reference.q.shape:
        raise ExoIlcInputError(f"eta must have shape {reference.q.shape}, got {np.shape(eta)}")
    return u_ff


def first_violation(q, qd, bound: StateBound) -> int | None:
    """The first sample whose state is out of ``bound`` or non-finite, or None.

    Parameters
    ----------
    q, qd : (N, n) arrays
        Positions and velocities of a trial.
    bound : StateBound
    """
    # Whole-array reductions first (fast); rows only when something is wrong.
    if (
        np.abs(q).max() <= bound.max_abs_q
        and np.abs(qd).max() <= bound.max_abs_qd
        and np.isfinite(q).all()
        and np.isfinite(qd).all()
    ):
        return None
    bad = (
        ~np.isfinite(q).all(axis=1)
        | ~np.isfinite(qd).all(axis=1)
        | (np.abs(q).max(axis=1) > bound.max_abs_q)
        | (np.abs(qd).max(axis=1) > bound.max_abs_qd)
    )
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def diverged(name: str, bound: StateBound, reference: Reference, sample: int) -> SimulationDiverged:
    """The error of a trial whose state left ``bound`` (or turned non-finite) at ``sample``.

    Parameters
    ----------
    name : str
        The plant's name (``"linearized"``, ``"nonlinear"``).
    bound : StateBound
    reference : Reference
        Its time grid names the moment.
    sample : int
        The first sample out of bounds.

    Returns
    -------
    SimulationDiverged
    """
    return SimulationDiverged(
        f"{name} plant: state left its bound (|q| <= {bound.max_abs_q} rad, "
        f"|qd| <= {bound.max_abs_qd} rad/s) or turned non-finite at "
        f"t = {reference.t[sample]:.4f} s",
        sample=sample,
    )


class Plant(ABC):
    """A system that runs one trial of the closed loop (feedback inside, feedforward given)."""

    def _eta(self, reference: Reference, eta) -> np.ndarray:
        """Disturbance samples: given, or the plant's own on the reference grid (cached)."""
        if eta is not None:
            return np.asarray(eta, dtype=float)
        cached = getattr(self, "_eta_cache", None)
        if cached is None or cached[0] is not reference.t:
            cached = (reference.t, self.disturbance(reference.t))
            self._eta_cache = cached
        return cached[1]

    #: Name used in records ("linearized", "nonlinear").
    name: str = "plant"
    n: int
    disturbance: Disturbance
    bound: StateBound

    @abstractmethod
    def run_trial(
        self,
        u_ff: np.ndarray,
        reference: Reference,
        feedback: PDFeedback,
        x0=None,
        eta: np.ndarray | None = None,
    ) -> TrialResult:
        """Run one trial.

        Parameters
        ----------
        u_ff : (N, n) array
            Learned feedforward (rad/s^2).
        reference : Reference
        feedback : PDFeedback
        x0 : (q0, qd0), optional
            Initial state; default the reference's (assumption A3, eq. 16).
        eta : (N, n) array, optional
            Disturbance samples for this trial; default ``self.disturbance(reference.t)``.

        Returns
        -------
        TrialResult

        Raises
        ------
        SimulationDiverged
            When the state turns NaN/Inf or leaves ``self.bound``.
        """

    def describe(self) -> dict:
        """Configuration for run records."""
        return {"name": self.name}

    def use_controller(self, controller) -> None:
        """Replace the computed-torque loop's model (eq. 9) from the next trial on.

        Parameters
        ----------
        controller : ArmModel
            The model the computed-torque loop uses.

        Raises
        ------
        ExoIlcInputError
            On plants without a controller model (the default).
        """
        raise ExoIlcInputError(f"the {self.name} plant has no controller model to replace")


@dataclass(frozen=True)
class PlantSpec:
    """What the rest of the package knows of a plant: how to build it and what it offers.

    Each plant registers one where it is defined (:func:`register_plant`); the run assembly
    builds plants from it (:func:`exo_ilc.sim.setup.build_plant`), the paper job writes its
    trajectories and picks the arm its playback shows from it, and one contract test runs
    over every registered plant (``tests/test_plant_contract.py``).

    Attributes
    ----------
    name : str
        As written in ``[run] plants`` and in records.
    build : callable
        ``build(scenario, arms, bound, disturbance) -> Plant``: the plant of a scenario.
    section : str or None
        The scenario section that configures it, beside ``[safety]`` (None: none).
    needs_arms : bool
        Whether it is built on the scenario's arms (the nominal model's computed torque).
    playback_arm : {"patient", "nominal"}
        The arm of :class:`~exo_ilc.sim.setup.ScenarioArms` whose URDF playback shows.
    patient_torque : bool
        Whether ``run_trial`` takes the patient's own torque (``tau_patient``).
    trajectories : bool
        Whether the paper job writes its trajectories (``trajectories.npz``, read back by
        ``exo-ilc play``).
    description : str
        One line for listings.
    playback_rank : int
        Where playback offers it among a run's plants (lowest first: the first a run has is
        what ``exo-ilc play`` shows without ``--plant``).
    """

    name: str
    build: Callable
    section: str | None
    needs_arms: bool
    playback_arm: str
    patient_torque: bool
    trajectories: bool = True
    description: str = ""
    playback_rank: int = 100


#: Every registered plant by name, in the order the modules registered them (the modules
#: register on import: :mod:`exo_ilc.sim.plants` imports them all).
REGISTERED: dict[str, PlantSpec] = {}


def register_plant(spec: PlantSpec) -> PlantSpec:
    """Register ``spec`` under its name (the plant's own module does, as it is defined).

    Parameters
    ----------
    spec : PlantSpec

    Returns
    -------
    PlantSpec
        ``spec``.
    """
    if spec.playback_arm not in ("patient", "nominal"):
        raise ValueError(f"plant {spec.name!r}: playback_arm must be 'patient' or 'nominal'")
    REGISTERED[spec.name] = spec
    return spec
