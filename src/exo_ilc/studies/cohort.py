"""Every law on every virtual patient: ``exo-ilc cohort``.

One task is one learning law on one patient (:mod:`exo_ilc.sim.patients`): the scenario (the
paper's by default) with that patient's nominal model and true arm on the nonlinear plant,
K trials. Tasks run through :mod:`exo_ilc.parallel.runner` (serially, on a local Dask cluster or on
an existing one); each result is stored in ``DIR/tasks/`` as it arrives, and ``cohort.csv`` is
assembled from the stored results, in patient and law order -- so it is the same whatever ran
where, and ``--resume`` computes only what is missing.

``cohort.csv`` has one row per patient and law (:mod:`exo_ilc.report.cohort_tables`).
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_ilc.checks import check_names, merge
from exo_ilc.config.scenario import Scenario, load_scenario
from exo_ilc.control.registry import DEFAULT_COHORT_LAWS, LAWS
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import atomic_write_bytes, check_outside_session
from exo_ilc.parallel.runner import RunOutcome, Task, TaskStore, run_tasks
from exo_ilc.report.cohort_tables import (
    CSV_HEAD,
    CSV_TAIL,
    cohort_csv,
    percentile_table,
    read_cohort_csv,
    trials_to_tolerance,
)
from exo_ilc.sim.mismatch import gain_mismatch, torque_mismatch
from exo_ilc.sim.patients import Population, VirtualPatient, draw_patients
from exo_ilc.sim.setup import setup_run

# cohort.csv's columns, writer, reader and tables (exo_ilc.report.cohort_tables) and the
# mismatch measures (exo_ilc.sim.mismatch) are importable from here as well.
__all__ = [
    "DEFAULT_LAWS",
    "CSV_HEAD",
    "CSV_TAIL",
    "CohortSettings",
    "CohortResult",
    "run_patient_law",
    "cohort_tasks",
    "run_cohort",
    "cohort_csv",
    "read_cohort_csv",
    "trials_to_tolerance",
    "percentile_table",
    "torque_mismatch",
    "gain_mismatch",
]

#: The laws a cohort runs by default (the registry's ``cohort_default`` laws).
DEFAULT_LAWS = DEFAULT_COHORT_LAWS


@dataclass(frozen=True)
class CohortSettings:
    """Everything a cohort task needs besides its patient and law (plain data).

    Attributes
    ----------
    config : dict
        The scenario configuration (the paper's by default).
    iterations : int
        Trials per run.
    seed : int
        The cohort's seed (patients are drawn from ``SeedSequence(seed).spawn``).
    population : Population
    base_dir : str or None
        Folder the scenario's relative file names are resolved from.
    """

    config: dict
    iterations: int
    seed: int = 0
    population: Population = field(default_factory=Population)
    base_dir: str | None = None

    def describe(self) -> dict:
        """What makes two cohorts' tasks interchangeable (stored in ``cohort.json``)."""
        return json.loads(
            json.dumps(
                {
                    "config": self.config,
                    "iterations": self.iterations,
                    "seed": self.seed,
                    "population": self.population.describe(),
                },
                allow_nan=True,
                default=str,
            )
        )


def patient_scenario(settings: CohortSettings, patient: VirtualPatient) -> Scenario:
    """The cohort's scenario with this patient's arm, on the nonlinear plant only."""
    base_dir = Path(settings.base_dir) if settings.base_dir else None
    override = merge(
        patient.scenario_override(),
        {"run": {"plants": ["nonlinear"], "iterations": int(settings.iterations)}},
    )
    scenario = Scenario(settings.config, f"cohort patient {patient.index}", base_dir)
    return scenario.with_config(override)


def _never(x):
    return "never" if x is None else int(x)


def run_patient_law(patient: VirtualPatient, law: str, settings: CohortSettings) -> dict:
    """One task of a cohort: ``law`` on ``patient``'s arm (runs on a worker).

    Parameters
    ----------
    patient : VirtualPatient
    law : str
        A registered law.
    settings : CohortSettings

    Returns
    -------
    dict
        ``{"row": {column: value}, "seconds": wall time of the task, "learning_seconds":
        of its trials and law updates, "trials": completed trials}``; the row has the
        columns :data:`CSV_HEAD` + :data:`CSV_TAIL`.
    """
    start = time.perf_counter()
    scenario = patient_scenario(settings, patient)
    tol = scenario.tolerance
    # In memory, on this worker; the law's own defaults unless the scenario names this law.
    setup = setup_run(scenario, "nonlinear", law=law, seed=patient.noise_seed)
    ref, arms = setup.reference, setup.arms
    mismatch = torque_mismatch(arms, ref)
    gain = gain_mismatch(arms, ref)
    learn_start = time.perf_counter()
    run = setup.run(settings.iterations)
    learning_seconds = time.perf_counter() - learn_start
    if run.interrupted:
        raise KeyboardInterrupt(run.stopped)  # never store a run cut short by Ctrl-C
    if run.iterations:
        err = run.records["max_abs_error"]
        first = run.first_within(tol)
        hits = np.flatnonzero(np.all(err <= tol, axis=1))
        first_all = int(hits[0]) + 1 if hits.size else None
        final = float(err[-1].max())
    else:
        first, first_all, final = [None] * ref.n, None, float("nan")
    row = {
        "patient": patient.index,
        "law": law,
        "sex": patient.sex,
        "body_mass": patient.body_mass,
        "height": patient.height,
        **{f"iterations_to_tol_j{j + 1}": _never(f) for j, f in enumerate(first)},
        "final_max_abs_error": final,
        "peak_abs_torque": float(run.peak_torque.max()) if run.iterations else float("nan"),
        "saturated_samples": int(run.saturated_samples.sum()),
        "iterations_to_tol_all": _never(first_all),
        "stopped": run.stopped or "",
        "torque_mismatch": mismatch,
        "gain_mismatch": gain,
        "mass_factor_upper_arm": patient.mass_factor[0],
        "mass_factor_forearm_hand": patient.mass_factor[1],
        "length_factor_upper_arm": patient.length_factor[0],
        "length_factor_forearm_hand": patient.length_factor[1],
        "com_shift_upper_arm": patient.com_shift[0],
        "com_shift_forearm_hand": patient.com_shift[1],
        "strength": "" if patient.strength is None else patient.strength,
    }
    return {
        "row": row,
        "seconds": time.perf_counter() - start,
        "learning_seconds": learning_seconds,
        "trials": run.iterations,
    }


def task_key(patient: int, law: str) -> str:
    """Key (and stored file name) of a cohort task."""
    return f"p{patient:06d}_{law}"


def cohort_tasks(patients: Sequence[VirtualPatient], laws: Sequence[str], settings: CohortSettings):
    """One :class:`~exo_ilc.parallel.runner.Task` per patient and law, patient-major.

    Parameters
    ----------
    patients : sequence of VirtualPatient
    laws : sequence of str
        Law names of the registry.
    settings : CohortSettings
    """
    return [
        Task(
            task_key(p.index, law),
            run_patient_law,
            (p, law, settings),
            f"patient {p.index}, law {law}",
            trials=settings.iterations,
        )
        for p in patients
        for law in laws
    ]


@dataclass
class CohortResult:
    """What :func:`run_cohort` did.

    Attributes
    ----------
    rows : list of dict
        The rows of cohort.csv (stored results of the requested patients and laws).
    run : RunOutcome
        This run's tasks (failures, how many were computed, where).
    skipped : int
        Tasks already stored (``resume``).
    total : int
        Tasks of the cohort.
    csv_path : Path
    tolerance : float
    """

    rows: list
    run: RunOutcome
    skipped: int
    total: int
    csv_path: Path
    tolerance: float

    @property
    def complete(self) -> bool:
        """Whether every task has a row."""
        return len(self.rows) == self.total


def check_laws(laws) -> tuple[str, ...]:
    """Validate law names: known, none repeated (an error names the first bad one).

    Parameters
    ----------
    laws : iterable of str
    """
    try:
        return check_names(laws, LAWS, "law")
    except ExoIlcInputError as exc:
        raise ExoIlcInputError(f"--laws: {exc}") from None


def _stored_row(store: TaskStore, key: str) -> bool:
    """Whether the stored task ``key`` holds a whole cohort row; a damaged one is removed.

    A task file edited by hand (a string for the row, a row without its columns) is computed
    again instead of breaking cohort.csv.
    """
    value = store.get(key)
    row = value.get("row") if isinstance(value, dict) else None
    whole = isinstance(row, dict) and all(c in row for c in CSV_HEAD + CSV_TAIL)
    if not whole:
        store.path(key).unlink(missing_ok=True)
    return whole


def _claim_folder(out: Path, manifest: Path) -> dict | None:
    """The manifest of the cohort in ``out``, None for a new or empty folder.

    A folder that holds anything but a cohort (no readable ``cohort.json``: the user's own
    files, a session, another command's outputs) is refused with nothing touched.
    """
    if out.exists() and not out.is_dir():
        raise ExoIlcInputError(f"--out {str(out)!r}: exists and is not a folder")
    check_outside_session(out, "--out")  # under a session; a session itself: below
    if not out.is_dir() or not any(p.is_file() or p.is_symlink() for p in out.rglob("*")):
        return None  # new, or only empty folders (e.g. a tasks/ made ready for it)
    if not manifest.is_file():
        raise ExoIlcInputError(
            f"--out {str(out)!r}: the folder is not empty and holds no cohort (no "
            f"{manifest.name}); choose a new or empty folder"
        )
    try:
        before = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ExoIlcInputError(f"{manifest}: not a cohort manifest ({exc})") from None
    if not isinstance(before, dict) or not {"config", "iterations", "seed"} <= set(before):
        raise ExoIlcInputError(f"{manifest}: not a cohort manifest (keys missing)")
    return before


def _open_store(out: Path, settings: CohortSettings, resume: bool) -> TaskStore:
    """The task store in ``out``, with ``cohort.json`` written for ``settings``.

    With ``resume`` the stored results are kept, and refused when an earlier run wrote them
    with other settings; without it they are discarded.
    """
    manifest = out / "cohort.json"
    before = _claim_folder(out, manifest)
    out.mkdir(parents=True, exist_ok=True)
    store = TaskStore(out / "tasks")
    described = settings.describe()
    if resume and before is not None:

        def canon(x):  # as JSON text: NaN (a schedule's hole) equals NaN
            return json.dumps(x, sort_keys=True, allow_nan=True)

        if canon(before) != canon(described):
            diff = sorted(k for k in described if canon(before.get(k)) != canon(described[k]))
            raise ExoIlcInputError(
                f"--resume: {manifest} was written with other settings ({', '.join(diff)}); "
                "rerun without --resume or with the same settings"
            )
    elif not resume:
        store.clear()
    text = json.dumps(described, indent=2, sort_keys=True, allow_nan=True) + "\n"
    atomic_write_bytes(manifest, text.encode())
    return store


def run_cohort(
    out,
    patients: int,
    laws: Sequence[str] = DEFAULT_LAWS,
    iterations: int = 30,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    config: dict | None = None,
    population: Population | None = None,
    base_dir: str | None = None,
    serial: bool | None = None,
) -> CohortResult:
    """Run (or resume) a cohort and write ``out/cohort.csv``.

    Parameters
    ----------
    out : path-like
        Output folder: ``cohort.csv``, ``cohort.json`` (the settings), ``tasks/`` (one stored
        result per task).
    patients : int
        Cohort size N.
    laws : sequence of str
        Registered laws (default :data:`DEFAULT_LAWS`).
    iterations : int
        Trials per run.
    seed : int
        Cohort seed.
    workers, scheduler
        Where tasks run (see :func:`exo_ilc.parallel.runner.run_tasks`).
    resume : bool
        Keep the results stored in ``out`` by an earlier run with the same settings and
        compute only the missing tasks; without it, stored results are discarded first.
    progress : bool
        A progress bar counting the trials of the tasks as they run.
    config : dict, optional
        Scenario configuration (default the paper's).
    population : Population, optional
    base_dir : str, optional
        Folder the scenario's relative file names are resolved from.
    serial : bool, optional
        See :func:`~exo_ilc.parallel.runner.run_tasks` (False: a 1-worker local cluster for
        ``workers=1``).

    Returns
    -------
    CohortResult
        The CSV holds every stored row; tasks that raised are in ``run.failures``.
    """
    laws = check_laws(laws)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ExoIlcInputError(f"--iterations must be a positive integer, got {iterations!r}")
    scenario = Scenario(copy.deepcopy(config)) if config is not None else load_scenario()
    if scenario.config["arm"]["urdf"]:
        raise ExoIlcInputError(
            "arm.urdf: a cohort's patients are anthropometric arms; use [arm] joints instead"
        )
    population = population or Population(joints=scenario.n_joints)
    settings = CohortSettings(scenario.config, iterations, seed, population, base_dir)
    cohort = draw_patients(patients, seed, settings.population)
    out = Path(out)
    store = _open_store(out, settings, resume)
    tasks = cohort_tasks(cohort, laws, settings)
    done = {key for key in store.valid_keys() if _stored_row(store, key)}
    todo = [t for t in tasks if t.key not in done]
    outcome = run_tasks(
        todo,
        workers=workers,
        scheduler=scheduler,
        on_result=lambda task, result: store.put(task.key, result),
        progress="cohort" if progress else False,
        keep_results=False,
        serial=serial,
    )
    rows = [store.get(t.key)["row"] for t in tasks if (store.path(t.key)).exists()]
    csv_path = out / "cohort.csv"
    atomic_write_bytes(csv_path, cohort_csv(rows).encode())
    return CohortResult(
        rows, outcome, len(tasks) - len(todo), len(tasks), csv_path, scenario.tolerance
    )
