"""The study of the paper's ambiguities: every combination of the law's options, one run each.

For each combination of :class:`~exo_ilc.control.base.SgnPDD2Options` the scenario's learning
loop runs on the linearized plant; a row records the max error (worst joint) at iterations 1,
10, 50 and K, the first iteration at which every joint is within the tolerance, and the band
of the last half of the run.
"""

from __future__ import annotations

import csv
import io
import itertools

import numpy as np

from exo_ilc.config.scenario import Scenario
from exo_ilc.control.sgn_pdd2 import SgnPDD2Options
from exo_ilc.parallel.runner import Task, run_tasks
from exo_ilc.sim.setup import setup_run

__all__ = ["ambiguity_study", "study_csv", "study_markdown", "STUDY_OPTIONS"]

#: The options studied (all of SgnPDD2Options but the deadband).
STUDY_OPTIONS = tuple(SgnPDD2Options.choices())


def _study_row(scenario: Scenario, combo: tuple) -> dict | None:
    """One combination of the options on the linearized plant (runs on a worker).

    Returns None when the run completed no iteration.
    """
    options = dict(zip(STUDY_OPTIONS, combo, strict=True))
    combination = scenario.overridden({"law": options}, "the study's options")
    run = setup_run(combination, "linearized", law="sgn_pdd2").run()
    tol = scenario.tolerance
    if run.iterations == 0:  # nothing to report for this combination
        return None
    err = run.records["max_abs_error"].max(axis=1)
    worst = run.records["max_abs_error"]
    last = run.iterations
    within = np.flatnonzero(np.all(worst <= tol, axis=1))
    check = min(50, run.iterations)
    return {
        **dict(zip(STUDY_OPTIONS, combo, strict=True)),
        "err_1": float(err[0]),
        "err_10": float(err[min(10, last) - 1]),
        "err_50": float(err[min(50, last) - 1]),
        "err_K": float(err[last - 1]),
        "first_all_within": int(within[0]) + 1 if within.size else None,
        "band_max": float(err[run.iterations // 2 :].max()),
        "meets_paper": bool(np.all(worst[check - 1] < 2 * tol) and err[check - 1] < err[0]),
        "stopped": run.stopped or "",
        "interrupted": run.interrupted,
    }


def _interrupted(row: dict | None) -> bool:
    return bool(row and row["interrupted"])


def ambiguity_study(
    scenario: Scenario,
    progress: bool = True,
    workers: int | None = 1,
    scheduler: str | None = None,
) -> list[dict]:
    """Run every combination of the law's options on the scenario's linearized plant.

    Parameters
    ----------
    scenario : Scenario
    progress : bool
        A progress bar counting finished combinations.
    workers : int, optional
        1 (default): serially in this process; otherwise the size of a local Dask cluster
        (None: all cores). See :func:`exo_ilc.parallel.runner.run_tasks`.
    scheduler : str, optional
        Address of an existing Dask scheduler instead.

    Returns
    -------
    list of dict
        One row per combination, in the order of the combinations: the options, ``err_1``,
        ``err_10``, ``err_50``, ``err_K`` (max over joints of max |e|, rad),
        ``first_all_within`` (iteration or None), ``band_max`` (worst max |e| over the last
        half), ``meets_paper`` (all joints below 2x the tolerance at iteration 50 and the
        error fell). A combination whose run completed no iteration has no row; after a
        SIGINT or SIGTERM the rows are those of the combinations done (serially: up to the
        one that was interrupted).
    """
    choices = SgnPDD2Options.choices()
    combos = list(itertools.product(*(choices[k] for k in STUDY_OPTIONS)))
    tasks = [
        Task(f"combo{i:04d}", _study_row, (scenario, combo), f"options {combo}")
        for i, combo in enumerate(combos)
    ]
    outcome = run_tasks(
        tasks,
        workers=workers,
        scheduler=scheduler,
        progress="option study" if progress else False,
        stop_when=_interrupted,
    )
    outcome.raise_first_failure()  # an error stops the command
    rows = (outcome.results.get(t.key) for t in tasks)
    return [row for row in rows if row is not None]


def study_csv(rows: list[dict]) -> str:
    """CSV text of the study rows.

    Parameters
    ----------
    rows : list of dict
        Study rows.
    """
    buf = io.StringIO()
    columns = [k for k in rows[0] if k != "interrupted"]  # "stopped" says it for people
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("never" if v is None else v) for k, v in row.items()})
    return buf.getvalue()


def study_markdown(rows: list[dict], default: SgnPDD2Options, tolerance: float) -> str:
    """Markdown: per option value, how many combinations meet the paper's claim; best rows.

    Parameters
    ----------
    rows : list of dict
        Study rows.
    default : SgnPDD2Options
        The default options (marked in the table).
    tolerance : float
        The paper's tolerance (rad).
    """
    lines = ["# The paper's ambiguities: option study (linearized plant)", ""]
    lines.append(
        f"{len(rows)} combinations. 'meets' = every joint below {2 * tolerance:g} rad at "
        "iteration 50 and the error fell; errors are the worst joint's max |e| (rad)."
    )
    lines += [
        "",
        "| option | value | combinations that meet | median err at 50 |",
        "|---|---|---|---|",
    ]
    for name in STUDY_OPTIONS:
        for value in SgnPDD2Options.choices()[name]:
            sel = [r for r in rows if r[name] == value]
            ok = sum(r["meets_paper"] for r in sel)
            med = float(np.median([r["err_50"] for r in sel])) if sel else float("nan")
            lines.append(f"| {name} | {value} | {ok} / {len(sel)} | {med:.3g} |")
    lines += ["", "The combinations that meet it, best final band first:", ""]
    keys = list(STUDY_OPTIONS)
    lines.append("| " + " | ".join(keys) + " | err 10 | err 50 | err K | all within tol | band |")
    lines.append("|" + "---|" * (len(keys) + 5))
    for r in sorted((r for r in rows if r["meets_paper"]), key=lambda r: r["band_max"]):
        cells = [str(r[k]) for k in keys]
        cells += [f"{r['err_10']:.3g}", f"{r['err_50']:.3g}", f"{r['err_K']:.3g}"]
        cells += [str(r["first_all_within"] or "never"), f"{r['band_max']:.3g}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Default combination:", ""]
    d = {k: getattr(default, k) for k in STUDY_OPTIONS}
    for r in rows:
        if all(r[k] == v for k, v in d.items()):
            lines.append(
                f"- {d}: err at 1 / 10 / 50 / K = {r['err_1']:.3g} / {r['err_10']:.3g} / "
                f"{r['err_50']:.3g} / {r['err_K']:.3g} rad; all joints within {tolerance:g} "
                f"rad first at iteration {r['first_all_within'] or 'never'}; band of the last "
                f"half up to {r['band_max']:.3g} rad"
            )
    lines.append("")
    return "\n".join(lines)
