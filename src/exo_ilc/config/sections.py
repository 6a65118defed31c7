"""The scenario's sections that other layers read, as typed, frozen values.

A scenario file is checked key by key against :data:`~exo_ilc.config.schema.SCHEMA` (every
check from :mod:`exo_ilc.checks`, errors naming the file and the key); the sections here are
built once from that checked configuration (:func:`scenario_sections`,
:attr:`~exo_ilc.config.scenario.Scenario.sections`), so that the run assembly
(:mod:`exo_ilc.sim.setup`) and the law registry read attributes, not TOML table names:

* :class:`RunSection` -- ``[run]``: iterations, tolerance, plants, seed;
* :class:`PlantSection` -- ``[nonlinear]`` and ``[safety]``: the patient's arm against the
  nominal one, the actuators, the safety bound;
* :class:`VariationSection` -- ``[initial_state]``, ``[measurement]``,
  ``[disturbance_variation]``: what changes from trial to trial;
* :class:`LawSection` -- ``[law]``: the law, its parameters, the wrappers around it
  (:meth:`LawSection.wrappers`);
* :class:`PatientModelSection` -- ``[patient_model]``: what ``newton_ilc`` learns on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from exo_ilc.control.lawspec import LawWrappers

__all__ = [
    "RunSection",
    "PlantSection",
    "VariationSection",
    "LawSection",
    "PatientModelSection",
    "ScenarioSections",
    "scenario_sections",
]


def _frozen(value):
    """Lists as tuples (a per-joint or per-segment value), numbers as they are."""
    return tuple(value) if isinstance(value, list | tuple) else value


@dataclass(frozen=True)
class RunSection:
    """``[run]``: how long a run is and what it runs on.

    Attributes
    ----------
    iterations : int
    tolerance : float
        Tracking tolerance (rad).
    stop_at_tolerance : bool
        Whether a run stops at its first trial with every joint within ``tolerance``.
    keep_iterations : tuple of int
        Iterations whose full signals are kept.
    plants : tuple of str
        The plants the scenario runs on, the first the default.
    seed : int
        Seed of everything random.
    """

    iterations: int
    tolerance: float
    stop_at_tolerance: bool
    keep_iterations: tuple[int, ...]
    plants: tuple[str, ...]
    seed: int


@dataclass(frozen=True)
class PlantSection:
    """``[nonlinear]`` and ``[safety]``: the patient's arm, the actuators, the safety bound.

    Attributes
    ----------
    mass_factor, length_factor, com_shift : float or tuple of float
        The patient's segments against the nominal arm's (one number, or one per segment).
    saturate : bool
        Whether torques are clipped at the effort limits.
    effort_limit : tuple of float
        N m per joint; empty: the URDF's.
    effort_fatigue : float
        Fraction the effort limits fall per trial.
    anti_windup : {"project", "freeze", "off"}
    with_disturbance : bool
    engine : {"compiled", "pinocchio"}
    max_abs_q, max_abs_qd : float
        The safety bound (rad, rad/s) beyond which a trial stops as diverged.
    """

    mass_factor: float | tuple[float, ...]
    length_factor: float | tuple[float, ...]
    com_shift: float | tuple[float, ...]
    saturate: bool
    effort_limit: tuple[float, ...]
    effort_fatigue: float
    anti_windup: str
    with_disturbance: bool
    engine: str
    max_abs_q: float
    max_abs_qd: float

    @property
    def same_arm(self) -> bool:
        """Whether the patient's arm is the nominal one (no mass, length or mass-centre change)."""
        factors = (self.mass_factor, self.length_factor, self.com_shift)
        neutral = (1.0, 1.0, 0.0)
        return all(
            all(v == n for v in (f if isinstance(f, tuple) else (f,)))
            for f, n in zip(factors, neutral, strict=True)
        )


@dataclass(frozen=True)
class VariationSection:
    """What changes from trial to trial: offsets, measurement noise, a varying disturbance.

    Attributes
    ----------
    q_offset : tuple of float
        Added to q_d(0) on every trial (rad).
    offset_sigma : float
        A random offset N(0, sigma) per joint, new every trial (rad).
    q_noise_sigma : float
        White noise on the measured q (rad).
    derivative_window : float
        0: qd, qdd by central differences; > 0: a zero-phase Savitzky-Golay window (s).
    scale_spread, sine_amplitude : float
        The trial-varying disturbance ``(1 + s xi) eta(t) + a xi' sin(2 pi t / T)``.
    """

    q_offset: tuple[float, ...]
    offset_sigma: float
    q_noise_sigma: float
    derivative_window: float
    scale_spread: float
    sine_amplitude: float


@dataclass(frozen=True)
class LawSection:
    """``[law]``: the scenario's law and what is put around it.

    Attributes
    ----------
    type : str
        A registered law.
    params : mapping
        Its parameters as the scenario gives them (``[law.params]``, and the paper's law's
        ``[law]`` keys), checked by the registry.
    forgetting_rate, forgetting_cutoff_hz : float
        High-pass forgetting (0 = off).
    max_torque_change : float
        A session's bound on the change of feedforward torque between trials (0 = none).
    """

    type: str
    params: Mapping
    forgetting_rate: float
    forgetting_cutoff_hz: float
    max_torque_change: float

    def wrappers(self, plant: PlantSection, anti_windup: str | None = None) -> LawWrappers:
        """The wrappers the scenario puts around its laws (forgetting, anti-windup).

        Parameters
        ----------
        plant : PlantSection
            Whether the actuators saturate, and the anti-windup asked for.
        anti_windup : {"project", "freeze", "off"}, optional
            Override of ``[nonlinear] anti_windup``.

        Returns
        -------
        LawWrappers
        """
        return LawWrappers(
            forgetting_rate=float(self.forgetting_rate),
            forgetting_cutoff_hz=float(self.forgetting_cutoff_hz),
            anti_windup=plant.anti_windup if anti_windup is None else anti_windup,
            saturate=bool(plant.saturate),
        )


@dataclass(frozen=True)
class PatientModelSection:
    """``[patient_model]``: what the Newton-type laws learn on.

    Attributes
    ----------
    secant_pairs : int
        > 0: the lifted model corrected by the last pairs of trials.
    trust_region : bool
        One damped step per trial, scaled by predicted vs observed.
    """

    secant_pairs: int
    trust_region: bool


@dataclass(frozen=True)
class ScenarioSections:
    """The sections of one scenario (see the module's list).

    Attributes
    ----------
    run : RunSection
    plant : PlantSection
    variation : VariationSection
    law : LawSection
    patient_model : PatientModelSection
    """

    run: RunSection
    plant: PlantSection
    variation: VariationSection
    law: LawSection
    patient_model: PatientModelSection


def scenario_sections(config: Mapping, law_params: Mapping) -> ScenarioSections:
    """The typed sections of a checked, complete scenario configuration.

    Parameters
    ----------
    config : mapping
        :attr:`~exo_ilc.config.scenario.Scenario.config` (checked against the schema, its
        per-joint values lists in the arm's order).
    law_params : mapping
        The scenario's law's parameters
        (:attr:`~exo_ilc.config.scenario.Scenario.law_params`).

    Returns
    -------
    ScenarioSections
    """
    run, nonlinear, safety = config["run"], config["nonlinear"], config["safety"]
    law, initial, measured = config["law"], config["initial_state"], config["measurement"]
    varying = config["disturbance_variation"]
    return ScenarioSections(
        run=RunSection(
            iterations=int(run["iterations"]),
            tolerance=float(run["tolerance"]),
            stop_at_tolerance=run["stop_at_tolerance"],
            keep_iterations=tuple(run["keep_iterations"]),
            plants=tuple(run["plants"]),
            seed=int(run["seed"]),
        ),
        plant=PlantSection(
            mass_factor=_frozen(nonlinear["patient_mass_factor"]),
            length_factor=_frozen(nonlinear["patient_length_factor"]),
            com_shift=_frozen(nonlinear["patient_com_shift"]),
            saturate=nonlinear["saturate"],
            effort_limit=tuple(nonlinear["effort_limit"]),
            effort_fatigue=nonlinear["effort_fatigue"],
            anti_windup=nonlinear["anti_windup"],
            with_disturbance=nonlinear["with_disturbance"],
            engine=nonlinear["engine"],
            max_abs_q=safety["max_abs_q"],
            max_abs_qd=safety["max_abs_qd"],
        ),
        variation=VariationSection(
            q_offset=tuple(initial["q_offset"]),
            offset_sigma=initial["offset_sigma"],
            q_noise_sigma=measured["q_noise_sigma"],
            derivative_window=measured["derivative_window"],
            scale_spread=varying["scale_spread"],
            sine_amplitude=varying["sine_amplitude"],
        ),
        law=LawSection(
            type=law["type"],
            params=MappingProxyType(dict(law_params)),
            forgetting_rate=law["forgetting_rate"],
            forgetting_cutoff_hz=law["forgetting_cutoff_hz"],
            max_torque_change=law["max_torque_change"],
        ),
        patient_model=PatientModelSection(
            secant_pairs=int(config["patient_model"]["secant_pairs"]),
            trust_region=config["patient_model"]["trust_region"],
        ),
    )
