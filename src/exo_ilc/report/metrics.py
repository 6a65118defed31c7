"""Metrics of learning runs: the long-format CSV, the summary table, run records."""

from __future__ import annotations

import csv
import io
import json
import platform
import sys
from importlib import metadata

import numpy as np

from exo_ilc.sim.learning import RECORD_KEYS, LearningRun

__all__ = [
    "METRICS_COLUMNS",
    "metrics_columns",
    "metrics_csv",
    "summary_markdown",
    "versions",
    "run_json",
    "final_band",
]

#: Columns of metrics.csv every run has, in order: the keys, then the per-iteration records
#: (the laws' own records go after the error records: :func:`metrics_columns`).
METRICS_COLUMNS = ("plant", "iteration", "joint", *RECORD_KEYS)
_ERRORS = 3  # max_abs_error, rms_error, abs_error_sum: the error records come first


def metrics_columns(runs: dict[str, LearningRun]) -> tuple[str, ...]:
    """The columns of metrics.csv for ``runs``: :data:`METRICS_COLUMNS` and what the laws record.

    A law's own records (its ``diagnostics``, the paper's law's ``M``, ``M1``, ``M2``) follow
    the error records, in the order the runs report them.

    Parameters
    ----------
    runs : dict of str to LearningRun
        Runs by plant name.
    """
    own: list[str] = []
    for run in runs.values():
        own += [key for key in run.records if key not in RECORD_KEYS and key not in own]
    cut = 3 + _ERRORS
    return (*METRICS_COLUMNS[:cut], *own, *METRICS_COLUMNS[cut:])


def metrics_csv(runs: dict[str, LearningRun]) -> str:
    """Long-format CSV text, one row per plant, iteration (1..K) and joint (1..n).

    Parameters
    ----------
    runs : dict of str to LearningRun
        Runs by plant name; a record a run has not is NaN.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    columns = metrics_columns(runs)
    writer.writerow(columns)
    for plant, run in runs.items():
        rec = run.records
        for i in range(run.iterations):
            for j in range(rec["max_abs_error"].shape[1]):
                row = [plant, i + 1, j + 1]
                row += [repr(float(rec[key][i, j])) if key in rec else "nan" for key in columns[3:]]
                writer.writerow(row)
    return buf.getvalue()


def final_band(run: LearningRun, start: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Min and max over iterations ``start..K`` (default: the last half) of max |e| per joint.

    Parameters
    ----------
    run : LearningRun
        A finished learning run.
    start : int, optional
        First iteration (1-based) of the band.
    """
    err = run.records["max_abs_error"]
    start = max(1, run.iterations // 2 + 1) if start is None else start
    tail = err[start - 1 :]
    return tail.min(axis=0), tail.max(axis=0)


def _fmt(x: float) -> str:
    return f"{x:.3g}" if np.isfinite(x) else "n/a"


def summary_markdown(
    runs: dict[str, LearningRun],
    tolerance: float,
    checkpoints=(1, 10, 50, 100),
    seconds: dict[str, float] | None = None,
) -> str:
    """The summary table: max |e_i| at checkpoints, first iteration within tolerance, band.

    Parameters
    ----------
    runs : dict of plant name to LearningRun
    tolerance : float
        rad.
    checkpoints : iterable of int
        Iterations to tabulate (those beyond a run's length are shown as n/a).
    seconds : dict, optional
        Run times per plant.

    Returns
    -------
    str
        Markdown.
    """
    lines = ["# Summary", ""]
    lines.append("Max |e_i| (rad) over the trial, per joint, at chosen iterations.")
    lines.append("")
    head = "| plant | joint | " + " | ".join(f"iter {k}" for k in checkpoints)
    head += f" | first iter <= {tolerance:g} rad | band, 2nd half (min-max) |"
    lines.append(head)
    lines.append("|" + "---|" * (4 + len(checkpoints)))
    for plant, run in runs.items():
        err = run.records["max_abs_error"]
        first = run.first_within(tolerance)
        lo, hi = final_band(run) if run.iterations else (np.full(3, np.nan),) * 2
        for j in range(err.shape[1]):
            cells = [_fmt(err[k - 1, j]) if k <= run.iterations else "n/a" for k in checkpoints]
            hit = str(first[j]) if first[j] is not None else "never"
            band = f"{_fmt(lo[j])} - {_fmt(hi[j])}"
            lines.append(f"| {plant} | {j + 1} | " + " | ".join(cells) + f" | {hit} | {band} |")
    lines.append("")
    for plant, run in runs.items():
        note = f"- {plant}: {run.iterations} iterations"
        if seconds and plant in seconds:
            note += f" in {seconds[plant]:.1f} s"
        sat = int(run.saturated_samples.sum()) if run.saturated_samples.size else 0
        if sat:
            note += f"; torque saturated at {sat} samples in all"
        if run.learned:
            note += f"; {run.stopped}"
        elif run.stopped:
            note += f"; STOPPED EARLY: {run.stopped}"
        lines.append(note)
    lines.append("")
    return "\n".join(lines)


def versions() -> dict[str, str]:
    """Versions of the package, its main dependencies and Python."""
    import exo_ilc

    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    out["exo-ilc"] = exo_ilc.__version__  # the code that ran, whatever is installed
    for dist in ("pin", "numpy", "scipy", "matplotlib", "meshcat", "yourdfpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def run_json(config: dict, extra: dict) -> str:
    """run.json text: the configuration, versions and whatever ``extra`` holds.

    Parameters
    ----------
    config : dict
        The run's configuration.
    extra : dict
        Further top-level keys.
    """
    doc = {"config": config, "versions": versions(), **extra}
    return json.dumps(_jsonable(doc), indent=2, allow_nan=False) + "\n"


def _jsonable(obj):
    """Plain JSON types; NaN (a hole of a schedule) becomes null."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    return str(obj)
