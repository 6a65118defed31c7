"""The one run assembly: a learning run set up from a scenario, a plant, a law and a seed.

Every command and study sets its runs up here -- ``paper``, ``compare``, ``study``,
``cohort``, the patient cases, sessions and the notebooks -- so that a run means the same
thing wherever it is made:

1. the arms (:func:`build_arms`): the nominal arm the controller knows and the patient's;
2. the plant (:func:`build_plant`): linearized or nonlinear, with the scenario's disturbance,
   saturation, effort limits, engine and safety bound;
3. the trial-to-trial variations (:func:`learning_options`): measurement noise, random initial
   offsets, a trial-varying disturbance, fatigue, a voluntary patient torque, seeded;
4. the models of the arm a law may ask for (:func:`~exo_ilc.sim.providers.law_providers`);
5. the law (:func:`scenario_law`): through the law registry with the scenario's gains and its
   wrappers (forgetting, anti-windup), :func:`~exo_ilc.control.registry.make_law`;
6. the loop (:meth:`RunSetup.run`, :func:`~exo_ilc.sim.learning.run_learning`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from exo_ilc.checks import check_number
from exo_ilc.config.scenario import Scenario
from exo_ilc.control.base import LearningLaw, PDFeedback, TrialData
from exo_ilc.control.registry import REGISTRY, LawContext, make_law
from exo_ilc.dynamics.identification import zero_phase_derivatives
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.human import patient_from_config
from exo_ilc.sim.learning import LearningRun, StopReason, run_learning
from exo_ilc.sim.patient_model import PatientModelOptions
from exo_ilc.sim.plant import Plant, StateBound
from exo_ilc.sim.plants import plant_spec
from exo_ilc.sim.providers import law_providers

__all__ = [
    "ScenarioArms",
    "build_arms",
    "build_plant",
    "learning_options",
    "law_context",
    "scenario_law",
    "RunSetup",
    "setup_run",
]


@dataclass(frozen=True)
class ScenarioArms:
    """The nominal arm the controller knows and the patient's arm (the nonlinear plant).

    Attributes
    ----------
    nominal, patient : ArmModel
        ``urdf_path`` is the URDF file of each when files were asked for (or when the
        scenario names a URDF), else None (built in memory).
    """

    nominal: ArmModel
    patient: ArmModel


def build_arms(scenario: Scenario, workdir: str | Path | None = None) -> ScenarioArms:
    """The nominal arm and the patient's (derived from the mismatch factors).

    The anthropometric arm (``[arm] joints``, 3 or 7) is scaled segment by segment
    (:meth:`~exo_ilc.arm.LimbParameters.scaled`); the arm of ``[arm] urdf`` takes one mass
    factor (:meth:`~exo_ilc.dynamics.rigid_body.ArmModel.with_scaled_masses`).

    Parameters
    ----------
    scenario : Scenario
    workdir : path-like, optional
        When given, the URDF files of the anthropometric arms are written there
        (``nominal/`` and ``patient/``, e.g. for playback) and loaded back. When omitted
        (the default) the arms are built in memory: no file is written or read, except the
        scenario's own ``arm.urdf`` if it names one.

    Returns
    -------
    ScenarioArms
    """
    plant = scenario.sections.plant
    params = scenario.arm_parameters()
    mass, length, shift = plant.mass_factor, plant.length_factor, plant.com_shift
    if params is None:
        urdf = scenario.urdf_path()
        nominal = ArmModel.load(urdf)
        if nominal.joint_names != scenario.joint_names:  # the file changed since it was read
            raise ExoIlcInputError(
                f"arm.urdf {str(urdf)!r}: joints {', '.join(nominal.joint_names)}, the scenario "
                f"was checked for {', '.join(scenario.joint_names)}"
            )
        # (validated with the scenario: one mass factor, no length or mass-centre change)
        patient = nominal.with_scaled_masses(mass) if mass != 1.0 else nominal
    else:
        folder = None if workdir is None else Path(workdir)
        nominal = ArmModel.from_parameters(params, folder and folder / "nominal")
        if plant.same_arm:
            patient = nominal
        else:
            patient = ArmModel.from_parameters(
                params.scaled(mass_factor=mass, length_factor=length, com_shift=shift),
                folder and folder / "patient",
            )
    return ScenarioArms(nominal=nominal, patient=patient)


def build_plant(scenario: Scenario, name: str, arms: ScenarioArms | None = None) -> Plant:
    """The plant called ``name`` of the scenario.

    The nonlinear plant uses the engine of the scenario's ``nonlinear.engine``
    ("compiled" or "pinocchio"); the musculoskeletal plant is MyoSuite's arm with the
    ``[musculoskeletal]`` options, driven by the nominal arm's computed torque (the
    ``myo`` extra).

    Parameters
    ----------
    scenario : Scenario
    name : {"linearized", "nonlinear", "musculoskeletal"}
    arms : ScenarioArms, optional
        Arms already built for the scenario (needed by the nonlinear and musculoskeletal
        plants).

    Returns
    -------
    Plant
    """
    spec = plant_spec(name)
    if spec.needs_arms and arms is None:
        raise ExoIlcInputError(f"the {name} plant needs the scenario's arms")
    section = scenario.sections.plant
    bound = StateBound(section.max_abs_q, section.max_abs_qd)
    return spec.build(scenario, arms, bound, scenario.disturbance())


def _noisy_measurement(
    sigma: float, seed: int, window: float = 0.0
) -> Callable[[int, TrialData], TrialData]:
    def measure(k: int, data: TrialData) -> TrialData:
        rng = np.random.default_rng([seed, k])
        q = data.q + rng.normal(0.0, sigma, data.q.shape)
        if window > 0:  # zero-phase Savitzky-Golay derivatives (what a careful encoder gives)
            _, qd, qdd = zero_phase_derivatives(data.t, q, window)
        else:
            qd = np.gradient(q, data.t, axis=0)
            qdd = np.gradient(qd, data.t, axis=0)
        return replace(data, q=q, qd=qd, qdd=qdd)

    return measure


def learning_options(scenario: Scenario, reference: Reference, seed: int | None = None) -> dict:
    """The trial-to-trial variations of a scenario as :func:`run_learning` keyword arguments.

    Parameters
    ----------
    scenario : Scenario
    reference : Reference
    seed : int, optional
        Default the scenario's ``[run] seed``. Iteration k of a run draws from the stream
        ``[seed, k, i]``, so a run never depends on what ran before it.

    Returns
    -------
    dict
        Some of ``measure``, ``offset_for``, ``eta_for``, ``initial_offset``, ``patient`` and
        ``before_trial`` (a :class:`~exo_ilc.sim.torque_map.FatigueSchedule` when
        ``[nonlinear] effort_fatigue`` > 0 with saturation).
    """
    seed = scenario.seed if seed is None else int(seed)
    sections = scenario.sections
    varies, plant = sections.variation, sections.plant
    out: dict = {"initial_offset": list(varies.q_offset)}
    sigma = varies.q_noise_sigma
    if sigma > 0:
        out["measure"] = _noisy_measurement(sigma, seed, varies.derivative_window)
    offset_sigma = varies.offset_sigma
    if offset_sigma > 0:
        fixed = np.asarray(varies.q_offset, float)
        out["offset_for"] = lambda k: (
            fixed + np.random.default_rng([seed, k, 1]).normal(0.0, offset_sigma, reference.n)
        )
    fatigue = plant.effort_fatigue
    if fatigue > 0 and plant.saturate:
        from exo_ilc.sim.torque_map import FatigueSchedule

        out["before_trial"] = FatigueSchedule(list(plant.effort_limit), fatigue)
    spread, sine = varies.scale_spread, varies.sine_amplitude
    if spread > 0 or sine > 0:
        eta = scenario.disturbance()(reference.t)
        shape = np.sin(2 * np.pi * reference.t / reference.duration)[:, None]

        def eta_for(k):
            xi = np.random.default_rng([seed, k, 2]).uniform(-1, 1, 2)
            return (1 + spread * xi[0]) * eta + sine * xi[1] * shape

        out["eta_for"] = eta_for
    patient = patient_from_config(scenario.config)  # [patient]: voluntary torque (none by default)
    if patient is not None:
        out["patient"] = patient
    return out


def law_context(
    scenario: Scenario,
    providers: Mapping[str, Callable] | None = None,
    reference: Reference | None = None,
) -> LawContext:
    """What the scenario's laws are built from: feedback, grid, providers.

    Parameters
    ----------
    scenario : Scenario
    providers : mapping, optional
        Models of the arm (see :class:`~exo_ilc.control.registry.LawContext`).
    reference : Reference, optional
        The run's reference (built from the scenario when omitted).

    Returns
    -------
    LawContext
    """
    ref = scenario.reference() if reference is None else reference
    return LawContext(
        feedback=scenario.feedback(),
        dt=ref.dt,
        n_samples=len(ref.t),
        providers=dict(providers or {}),
    )


def scenario_law(
    scenario: Scenario,
    name: str | None = None,
    params: Mapping | None = None,
    providers: Mapping[str, Callable] | None = None,
    reference: Reference | None = None,
) -> tuple[LearningLaw, PDFeedback]:
    """The scenario's law (``[law] type`` and ``[law.params]``) or the registered law ``name``.

    Wrapped as the scenario asks (:meth:`~exo_ilc.config.sections.LawSection.wrappers`): with
    ``[law] forgetting_rate`` > 0 in high-pass forgetting; with ``[nonlinear] saturate`` in
    anti-windup, except the laws that keep within the limits by themselves.

    Parameters
    ----------
    scenario : Scenario
    name : str, optional
        A law of the registry; default the scenario's own.
    params : mapping, optional
        Its gains; default the scenario's ``[law.params]`` when ``name`` is the scenario's
        law, else the law's defaults (:meth:`~exo_ilc.config.scenario.Scenario.params_for`).
    providers : mapping, optional
        Models of the arm for the laws that need one.
    reference : Reference, optional
        The run's reference (built from the scenario when omitted).

    Returns
    -------
    law : LearningLaw
    feedback : PDFeedback
    """
    name = scenario.law_name if name is None else name
    params = scenario.params_for(name, params)
    context = law_context(scenario, providers, reference)
    sections = scenario.sections
    wrappers = sections.law.wrappers(sections.plant)
    return make_law(name, context, params, wrappers)


@dataclass
class RunSetup:
    """A learning run, set up and ready to run.

    Attributes
    ----------
    scenario : Scenario
    arms : ScenarioArms
    plant : Plant
        The plant the run drives.
    reference : Reference
    law : LearningLaw or None
        None when the plant cannot supply a model the law needs (:attr:`missing`).
    feedback : PDFeedback or None
    options : dict
        :func:`learning_options`.
    providers : dict
        The models of the arm handed to the law.
    law_name : str
    missing : tuple of str
        Providers the law needs that the plant has not.
    """

    scenario: Scenario
    arms: ScenarioArms
    plant: Plant
    reference: Reference
    law: LearningLaw | None
    feedback: PDFeedback | None
    options: dict
    providers: dict
    law_name: str
    missing: tuple[str, ...] = field(default=())

    def run(
        self,
        iterations: int | None = None,
        keep=(),
        progress: bool | str = False,
    ) -> LearningRun:
        """Run the learning loop (:func:`~exo_ilc.sim.learning.run_learning`).

        Parameters
        ----------
        iterations : int, optional
            Trials (default the scenario's ``run.iterations``).
        keep : iterable of int
            Iterations whose full signals are kept.
        progress : bool or str
            A progress bar (its label, when a string).

        Returns
        -------
        LearningRun
            Stopped at the first trial with every joint within ``run.tolerance`` when the
            scenario's ``run.stop_at_tolerance`` is true. A run that did not start (``stop``
            is :attr:`StopReason.NOT_RUN`) when the law needs a model the plant has not.
        """
        if self.missing:
            run = LearningRun(plant=self.plant.name, law=self.law_name)
            run.stop = StopReason.NOT_RUN
            run.stopped = (
                f"not run: the law needs {', '.join(self.missing)}, which the "
                f"{self.plant.name} plant has not"
            )
            return run
        n = self.scenario.iterations if iterations is None else int(iterations)
        stop = self.scenario.sections.run.stop_at_tolerance
        return run_learning(
            self.plant,
            self.law,
            self.feedback,
            self.reference,
            n,
            keep=keep,
            progress=progress,
            stop_within=self.scenario.tolerance if stop else None,
            **self.options,
        )


def setup_run(
    scenario: Scenario,
    plant: str | None = None,
    law: str | None = None,
    params: Mapping | None = None,
    seed: int | None = None,
    workdir: str | Path | None = None,
    arms: ScenarioArms | None = None,
) -> RunSetup:
    """A learning run of ``scenario``: arms, plant, variations, providers and law.

    Parameters
    ----------
    scenario : Scenario
    plant : {"linearized", "nonlinear"}, optional
        Default the scenario's first ``run.plants``.
    law : str, optional
        A registered law; default the scenario's ``[law] type``.
    params : mapping, optional
        The law's gains (see :func:`scenario_law`).
    seed : int, optional
        Seed of the trial-to-trial variations; default the scenario's ``run.seed``.
    workdir : path-like, optional
        Where the anthropometric arms' URDF files are written (in memory when omitted).
    arms : ScenarioArms, optional
        Arms already built (shared by the plants of one scenario).

    Returns
    -------
    RunSetup
    """
    sections = scenario.sections
    plant_name = sections.run.plants[0] if plant is None else plant
    if seed is not None:  # the same rule as the scenario's run.seed
        seed = check_number(seed, "seed", 0, 2**63 - 1, integer=True)
    reference = scenario.reference()
    arms = build_arms(scenario, workdir) if arms is None else arms
    built_plant = build_plant(scenario, plant_name, arms)
    options = learning_options(scenario, reference, seed)  # per run: some hold trial state
    learned = sections.patient_model
    patient_options = PatientModelOptions(
        secant_pairs=learned.secant_pairs, trust_region=learned.trust_region
    )
    providers = law_providers(
        built_plant, reference, arms, options.get("before_trial"), patient_options
    )
    name = scenario.law_name if law is None else law
    needs = REGISTRY[name].needs if name in REGISTRY else ()
    missing = tuple(need for need in needs if need not in providers)
    built, feedback = (None, None)
    if not missing:
        built, feedback = scenario_law(scenario, name, params, providers, reference)
    return RunSetup(
        scenario=scenario,
        arms=arms,
        plant=built_plant,
        reference=reference,
        law=built,
        feedback=feedback,
        options=options,
        providers=providers,
        law_name=name,
        missing=missing,
    )
