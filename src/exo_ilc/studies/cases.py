"""One robustness scenario learned by one law, with what the law learned: a patient case.

The studies of learning the patient (``benchmarks/learning_the_patient.py``, notebook 06,
``docs/learning-the-patient.md``) run such cases; each is set up by
:func:`exo_ilc.sim.setup.setup_run` like every other run.
"""

from __future__ import annotations

from dataclasses import dataclass

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import Scenario, load_scenario
from exo_ilc.control.base import LearningLaw
from exo_ilc.sim.learning import LearningRun
from exo_ilc.sim.patient_model import PatientModel
from exo_ilc.sim.setup import ScenarioArms, setup_run

__all__ = ["PatientCase", "run_patient_case", "learned_model"]


@dataclass
class PatientCase:
    """One learned case: the run, the provider (identification history) and the arms.

    Attributes
    ----------
    run : LearningRun
    provider : PatientModel or None
        None for laws that learn no model.
    arms : ScenarioArms
        The nominal arm and the true patient.
    """

    run: LearningRun
    provider: PatientModel | None
    arms: ScenarioArms


def learned_model(law: LearningLaw) -> PatientModel | None:
    """The patient model a (possibly wrapped) Newton-type law learns on, else None.

    Parameters
    ----------
    law : LearningLaw
        As built by the registry (wrappers keep the law they wrap as ``inner``).

    Returns
    -------
    PatientModel or None
    """
    while law is not None and not isinstance(getattr(law, "model_for", None), PatientModel):
        law = getattr(law, "inner", None)
    return None if law is None else law.model_for


def run_patient_case(
    scenario_name: str,
    law: str = "newton_ilc",
    iterations: int = 6,
    seed: int = 0,
    config: dict | None = None,
    override: dict | None = None,
    progress: bool = False,
    params: dict | None = None,
) -> PatientCase:
    """One robustness scenario learned by a registered law.

    Parameters
    ----------
    scenario_name : str
        One of :data:`exo_ilc.config.robustness.SCENARIOS` (nonlinear ones for the laws
        that learn the patient).
    law : str
        A registered law, e.g. ``"newton_ilc"``, ``"newton_ilc_adaptive_ct"``, or
        ``"norm_optimal"`` on the nominal model for contrast.
    iterations : int
    seed : int
    config : dict, optional
        The user's scenario (default the paper's).
    override : dict, optional
        Scenario keys set on top of the robustness scenario (e.g. another mismatch, or a
        shorter ``run.duration``); validated like a scenario file.
    progress : bool
    params : dict, optional
        The law's gains (its defaults where omitted).

    Returns
    -------
    PatientCase
    """
    base = Scenario(config) if config is not None else load_scenario()
    scenario = case_scenario(base, scenario_name)
    if override:
        scenario = scenario.overridden(override, f"{scenario.source} + override")
    setup = setup_run(scenario, law=law, params=params or {}, seed=seed)
    run = setup.run(iterations, progress=progress)
    return PatientCase(run, learned_model(setup.law), setup.arms)
