"""Assist-as-needed metrics, ``assistance.csv`` and figures (robot share and error per trial).

Per trial of a run on the nonlinear arm (:attr:`~exo_ilc.sim.learning.LearningRun.effort`):

* ``max_abs_error``, ``rms_error`` -- of the worst joint (rad);
* ``robot_effort`` = int sum_j |tau_robot,j| dt and ``patient_effort`` = int sum_j
  |tau_patient,j| dt (N m s, trapezoidal rule over the samples);
* ``robot_share`` = robot / (robot + patient).

:func:`write_assistance` is what ``exo-ilc compare`` calls: ``assistance.csv`` (one row per
law, scenario and iteration, for every case whose plant reports torques) and one figure
``assist_<scenario>.png/.svg`` per scenario with a patient.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from exo_ilc.control.assist import DEFAULT_BAND
from exo_ilc.io import atomic_write_bytes
from exo_ilc.report.figures import ReportFigure, integer_ticks, save_figure
from exo_ilc.sim.learning import LearningRun

__all__ = [
    "ASSISTANCE_COLUMNS",
    "assistance_metrics",
    "assistance_rows",
    "assistance_csv",
    "fig_assistance",
    "write_assistance",
]

#: The columns of assistance.csv, in order (a contract: names and order do not change).
ASSISTANCE_COLUMNS = (
    "law",
    "scenario",
    "iteration",
    "max_abs_error",
    "rms_error",
    "robot_effort",
    "patient_effort",
    "robot_share",
)


def assistance_metrics(run: LearningRun) -> dict[str, np.ndarray]:
    """Per-iteration metrics of a run, each a (K,) array (keys: the CSV's metric columns).

    Runs without torque records (linearized plant) give empty arrays.

    Parameters
    ----------
    run : LearningRun
        A finished learning run.
    """
    if not run.effort:
        return {key: np.zeros(0) for key in ASSISTANCE_COLUMNS[3:]}
    robot = run.effort["robot"].sum(axis=1)
    patient = run.effort["patient"].sum(axis=1)
    total = robot + patient
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(total > 0, robot / total, np.nan)
    return {
        "max_abs_error": run.records["max_abs_error"].max(axis=1),
        "rms_error": run.records["rms_error"].max(axis=1),
        "robot_effort": robot,
        "patient_effort": patient,
        "robot_share": share,
    }


def assistance_rows(results) -> list[tuple]:
    """Rows of assistance.csv from compare's results (objects with law, scenario, run).

    Parameters
    ----------
    results : sequence
        Compare results (objects with ``law``, ``scenario`` and ``run``).
    """
    rows = []
    for r in results:
        m = assistance_metrics(r.run)
        for k in range(m["robot_effort"].size):
            rows.append(
                (r.law, r.scenario, k + 1, *(float(m[c][k]) for c in ASSISTANCE_COLUMNS[3:]))
            )
    return rows


def assistance_csv(results) -> str:
    """assistance.csv text (header :data:`ASSISTANCE_COLUMNS`).

    Parameters
    ----------
    results : sequence
        Compare results (objects with ``law``, ``scenario`` and ``run``).
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(ASSISTANCE_COLUMNS)
    for row in assistance_rows(results):
        writer.writerow([*row[:3], *(repr(x) for x in row[3:])])
    return buf.getvalue()


def fig_assistance(runs: dict, scenario: str, band: float = DEFAULT_BAND) -> Figure:
    """Robot share and max error (worst joint) per trial of each law on one scenario.

    Parameters
    ----------
    runs : dict of law name to LearningRun
    scenario : str
    band : float
        The acceptable error (rad), drawn on the error panel.
    """
    fig = ReportFigure(figsize=(8.5, 6.4), layout="constrained")
    ax_share, ax_err = fig.subplots(2, 1, sharex=True)
    styles = ["-", "--", ":", "-."]
    for i, (law, run) in enumerate(runs.items()):
        m = assistance_metrics(run)
        if not m["robot_share"].size:
            continue
        k = np.arange(1, m["robot_share"].size + 1)
        style = dict(ls=styles[i // 10 % 4], color=f"C{i % 10}")
        label = law + (" (stopped)" if run.stopped else "")
        ax_share.plot(k, m["robot_share"], label=label, **style)
        ax_err.semilogy(k, m["max_abs_error"], label=label, **style)
    ax_share.set_ylim(0.0, 1.02)
    ax_share.set_ylabel("robot share of the effort")
    ax_share.set_title(f"Assistance - scenario {scenario}")
    ax_err.axhline(band, color="k", lw=1, ls="--", label=f"band {band:g} rad")
    ax_err.set_xlabel("trial k")
    ax_err.set_ylabel("max over joints of max |e| (rad)")
    for ax in (ax_share, ax_err):
        ax.grid(True, which="both", alpha=0.3)
    ax_share.legend(fontsize="x-small", ncol=2)
    ax_err.legend(fontsize="x-small", ncol=2)
    integer_ticks(ax_err)
    return fig


def write_assistance(results, out: str | Path, band: float = DEFAULT_BAND) -> list[Path]:
    """assistance.csv and the figures of the scenarios with a patient, into ``out``.

    Parameters
    ----------
    results : list of Case
        What :func:`exo_ilc.studies.compare.compare` returns.
    out : path-like
        Output folder (exists).
    band : float

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    path = out / "assistance.csv"
    atomic_write_bytes(path, assistance_csv(results).encode())
    written = [path]
    scenarios = []
    for r in results:
        patient = r.run.effort.get("patient") if r.run.effort else None
        if patient is not None and patient.sum() > 0 and r.scenario not in scenarios:
            scenarios.append(r.scenario)
    for sc in scenarios:
        runs = {r.law: r.run for r in results if r.scenario == sc}
        written += save_figure(fig_assistance(runs, sc, band), out / f"assist_{sc}")
    return written
