"""A case: one law learning on one robustness scenario, set up by the one run assembly.

``exo-ilc compare`` runs every law on every scenario as cases (:mod:`exo_ilc.studies.compare`,
in workers); the studies of learning the patient (``benchmarks/learning_the_patient.py``,
notebook 06, ``docs/learning-the-patient.md``) run cases and look at what the law learned
(``models=True``). Each is set up by :func:`exo_ilc.sim.setup.setup_run` like every run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import Scenario, load_scenario
from exo_ilc.control.base import LearningLaw
from exo_ilc.sim.learning import LearningRun
from exo_ilc.sim.patient_model import PatientModel
from exo_ilc.sim.setup import ScenarioArms, setup_run

__all__ = ["Case", "run_case", "learned_model"]


@dataclass
class Case:
    """One law on one scenario: its run and, when asked for, what it learned and the arms.

    Attributes
    ----------
    law, scenario, plant : str
        Names of the law, the scenario and the plant.
    run : LearningRun
        The learning run.
    provider : PatientModel or None
        The patient model the law learned (identification history); None for laws that
        learn no model, and unless :func:`run_case` was asked for ``models``.
    arms : ScenarioArms or None
        The nominal arm and the true patient (with ``models`` only).
    """

    law: str
    scenario: str
    plant: str
    run: LearningRun
    provider: PatientModel | None = None
    arms: ScenarioArms | None = None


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


def run_case(
    law: str,
    scenario: str,
    iterations: int,
    seed: int = 0,
    config: dict | None = None,
    workdir: str | None = None,
    base_dir: str | None = None,
    *,
    override: dict | None = None,
    params: dict | None = None,
    progress: bool = False,
    models: bool = False,
) -> Case:
    """Run one registered law on one robustness scenario (picklable arguments, for a worker).

    Parameters
    ----------
    law : str
        A registered law, e.g. ``"pd_type"``, ``"newton_ilc"``.
    scenario : str
        One of :data:`exo_ilc.config.robustness.SCENARIOS`.
    iterations : int
        Trials.
    seed : int
        Seed of the random scenarios.
    config : dict, optional
        The user's scenario configuration (default the paper's); never modified.
    workdir : str, optional
        Folder to write the arms' URDF files into; by default they are built in memory.
    base_dir : str, optional
        Folder the configuration's relative file names (reference, URDF) are resolved from:
        the scenario file's, wherever the worker runs.
    override : dict, optional
        Scenario keys set on top of the robustness scenario (e.g. another mismatch, or a
        shorter ``run.duration``, or ``{"nonlinear": {"anti_windup": "off"}}``); validated
        like a scenario file.
    params : dict, optional
        The law's gains; default the scenario's ``[law.params]`` for the scenario's own law,
        the law's defaults for any other.
    progress : bool
        A progress bar in the terminal.
    models : bool
        Keep the learned patient model and the arms in the case (in this process: they
        are not sent back from a worker).

    Returns
    -------
    Case
    """
    folder_of_files = Path(base_dir) if base_dir else None
    base = Scenario(config, base_dir=folder_of_files) if config is not None else load_scenario()
    case = case_scenario(base, scenario)
    if override:
        case = case.overridden(override, f"{case.source} + override")
    folder = None if workdir is None else f"{workdir}/{scenario}_{law}"
    setup = setup_run(case, law=law, params=params, seed=seed, workdir=folder)
    run = setup.run(iterations, progress=progress)
    if not models:
        return Case(law, scenario, setup.plant.name, run)
    return Case(law, scenario, setup.plant.name, run, learned_model(setup.law), setup.arms)
