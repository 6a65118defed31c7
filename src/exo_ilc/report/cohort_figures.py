"""Figures of a virtual-patient cohort (``exo-ilc cohort``), from the rows of cohort.csv.

* :func:`fig_cohort_cdf` -- the cumulative distribution of trials to tolerance, per law;
* :func:`fig_cohort_mismatch` -- each patient's final error against the mismatch of the
  nominal model (the gain mismatch of the computed-torque loop,
  :func:`exo_ilc.studies.cohort.gain_mismatch`), per law.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from exo_ilc.report.cohort_tables import trials_to_tolerance
from exo_ilc.report.figures import ReportFigure, integer_ticks

__all__ = ["fig_cohort_cdf", "fig_cohort_mismatch"]


def fig_cohort_cdf(rows: Sequence[dict], laws: Sequence[str], iterations: int) -> Figure:
    """Share of patients with every joint within tolerance after k trials, per law.

    Parameters
    ----------
    rows : sequence of dict
        Rows of cohort.csv (:func:`exo_ilc.studies.cohort.read_cohort_csv` or the task results).
    laws : sequence of str
    iterations : int
        K, the right end of the axis (patients that never reach the tolerance keep the curve
        below 1).
    """
    fig = ReportFigure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    k = np.arange(0, iterations + 1)
    styles = ["-", "--", ":", "-."]
    for i, law in enumerate(laws):
        v = trials_to_tolerance(rows, law)
        if not v.size:
            continue
        share = (v[None, :] <= k[:, None]).mean(axis=1)
        ax.step(k, share, where="post", ls=styles[i % 4], label=f"{law} ({v.size} patients)")
    ax.set_xlim(0, iterations)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("trials k")
    ax.set_ylabel("share of patients within tolerance (all joints)")
    ax.set_title("Cohort: cumulative distribution of trials to tolerance")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    integer_ticks(ax)
    return fig


def fig_cohort_mismatch(rows: Sequence[dict], laws: Sequence[str], tolerance: float) -> Figure:
    """Final max |e| (worst joint) against the patient's gain mismatch, per law (log y).

    The gain mismatch ``max ||A_true^-1 A_nom - I||_2`` along the reference says how far the
    computed-torque loop is from the ``qdd = u`` the laws are designed for; it separates the
    patients a law fails on better than the torque mismatch does.

    Parameters
    ----------
    rows : sequence of dict
    laws : sequence of str
    tolerance : float
        Drawn as a horizontal line (rad).
    """
    fig = ReportFigure(figsize=(9.0, 4.5), layout="constrained")
    ax = fig.subplots()
    markers = "os^vDx+*<>p"
    for i, law in enumerate(laws):
        sel = [r for r in rows if r["law"] == law]
        if not sel:
            continue
        x = np.array([float(r["gain_mismatch"]) for r in sel])
        y = np.array([float(r["final_max_abs_error"]) for r in sel])
        ax.scatter(x, y, s=14, marker=markers[i % len(markers)], alpha=0.7, label=law)
    ax.axhline(tolerance, color="k", lw=0.8, ls="--", label=f"tolerance {tolerance:g} rad")
    ax.set_yscale("log")
    ax.set_xlabel("gain mismatch of the nominal model, max ||A_true^-1 A_nom - I||_2")
    ax.set_ylabel("final max |e| (rad, worst joint)")
    ax.set_title("Cohort: final error against the patient's mismatch")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig
