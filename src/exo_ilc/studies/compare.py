"""Every law on every robustness scenario: ``exo-ilc compare``.

The scenarios are data (``scenarios/robustness.toml``, see :mod:`exo_ilc.config.robustness`):
the paper's scenario (or the user's) with a patient mismatch, weak actuators, sensor noise,
random initial offsets or a trial-varying disturbance applied. The laws come from the law
registry (:mod:`exo_ilc.control.registry`); each law on each scenario is a case
(:func:`exo_ilc.studies.cases.run_case`).
"""

from __future__ import annotations

import csv
import io

import numpy as np

from exo_ilc.checks import check_names
from exo_ilc.config.robustness import DEFAULT_SCENARIOS, SCENARIOS
from exo_ilc.control.registry import LAWS
from exo_ilc.parallel.runner import Task, run_tasks
from exo_ilc.sim.learning import LearningRun
from exo_ilc.studies.cases import Case, run_case

__all__ = [
    "COMPARE_COLUMNS",
    "compare",
    "compare_csv",
    "ITERATION_COLUMNS",
    "compare_iterations_csv",
]

COMPARE_COLUMNS = (
    "law",
    "scenario",
    "plant",
    "iterations_to_tol_j1",
    "iterations_to_tol_j2",
    "iterations_to_tol_j3",
    "final_max_abs_error",
    "monotonic",
    "peak_abs_input",
    "stopped",
)


def _monotonic(run: LearningRun) -> bool:
    if run.iterations < 2:
        return False
    rms = np.sqrt((run.records["rms_error"] ** 2).sum(axis=1))  # 2-norm of e, all joints
    return bool(run.iterations > 1 and np.all(np.diff(rms) <= 1e-9 * rms[:-1]))


def compare_csv(results: list[Case], tolerance: float) -> str:
    """compare.csv text: one row per case, columns :data:`COMPARE_COLUMNS`.

    Parameters
    ----------
    results : list of Case
    tolerance : float
        rad, for the iterations-to-tolerance columns.

    Returns
    -------
    str
        The last column, ``stopped``, is empty for a run that did every iteration and the
        reason otherwise (diverged, left the safety bound, interrupted).
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    done = [r.run.records["max_abs_error"].shape[1] for r in results if r.run.iterations]
    n = max(done, default=3)  # one iterations_to_tol column per joint (3 on the paper's arm)
    per_joint = [f"iterations_to_tol_j{j + 1}" for j in range(n)]
    writer.writerow([*COMPARE_COLUMNS[:3], *per_joint, *COMPARE_COLUMNS[6:]])
    for r in results:
        run = r.run
        if run.iterations:
            first = run.first_within(tolerance)
            final = float(run.records["max_abs_error"][-1].max())
            peak = float(run.records["peak_abs_input"].max())
        else:
            first, final, peak = [None] * n, float("nan"), float("nan")
        cells = [r.law, r.scenario, r.plant]
        cells += ["never" if f is None else str(f) for f in first]
        cells += [repr(final), "true" if _monotonic(run) else "false", repr(peak)]
        cells.append(" ".join((run.stopped or "").split()))  # empty: ran every iteration
        writer.writerow(cells)
    return buf.getvalue()


def _interrupted(result: Case) -> bool:
    return result.run.interrupted


#: Columns of compare_iterations.csv: one row per law, scenario, iteration and joint.
ITERATION_COLUMNS = (
    "law",
    "scenario",
    "plant",
    "iteration",
    "joint",
    "max_abs_error",
    "peak_abs_input",
    "peak_abs_feedforward",
    "saturated_samples",
)


def compare_iterations_csv(results: list[Case]) -> str:
    """compare_iterations.csv text: one row per law, scenario, iteration and joint.

    Per law, scenario, iteration (1-based) and joint (1-based): the max |e| (rad), max |u| and
    max |u_ff| over the trial (rad/s^2) and the number of samples whose torque was clipped.

    Parameters
    ----------
    results : list of Case
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(ITERATION_COLUMNS)
    for r in results:
        rec = r.run.records
        for k in range(r.run.iterations):
            for j in range(rec["max_abs_error"].shape[1]):
                writer.writerow(
                    [r.law, r.scenario, r.plant, k + 1, j + 1]
                    + [repr(float(rec[c][k, j])) for c in ITERATION_COLUMNS[5:8]]
                    + [int(rec["saturated_samples"][k, j])]
                )
    return buf.getvalue()


def compare(
    laws=LAWS,
    scenarios=DEFAULT_SCENARIOS,
    iterations: int = 50,
    seed: int = 0,
    workers: int | None = None,
    workdir: str | None = None,
    progress: bool = True,
    config: dict | None = None,
    scheduler: str | None = None,
    base_dir: str | None = None,
) -> list[Case]:
    """Run every law on every scenario, through :func:`exo_ilc.parallel.runner.run_tasks`.

    Parameters
    ----------
    workers : int, optional
        1: serially in this process; otherwise the size of the local Dask cluster (default:
        all cores).
    scheduler : str, optional
        Address of an existing Dask scheduler instead (``tcp://HOST:PORT``).
    base_dir : str, optional
        Folder ``config``'s relative file names are resolved from (see :func:`run_case`).

    Returns
    -------
    list of Case
        In the order laws x scenarios. After a SIGINT or SIGTERM only the cases that ran
        (completely or up to the interruption) are returned.
    """
    laws = check_names(laws, LAWS, "law")
    scenarios = check_names(scenarios, SCENARIOS, "scenario")
    tasks = [
        Task(
            f"{sc}.{law}",
            run_case,
            (law, sc, iterations, seed, config, workdir, base_dir),
            f"law {law}, scenario {sc}",
            trials=iterations,
        )
        for sc in scenarios
        for law in laws
    ]
    outcome = run_tasks(
        tasks,
        workers=workers,
        scheduler=scheduler,
        progress="compare" if progress else False,
        stop_when=_interrupted,
    )
    outcome.raise_first_failure()  # an error stops the command
    return [outcome.results[t.key] for t in tasks if t.key in outcome.results]
