"""cohort.csv: its columns (a contract), its writer and reader, and the percentile table.

One row per patient and law; the first columns are :data:`CSV_HEAD` (the
``iterations_to_tol_j*`` columns, as in compare.csv, are the first trial whose max |e| on that
joint is within the scenario's tolerance, or ``never``), followed by :data:`CSV_TAIL`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "CSV_HEAD",
    "CSV_TAIL",
    "cohort_csv",
    "read_cohort_csv",
    "trials_to_tolerance",
    "percentile_table",
]

#: The first columns of cohort.csv (a contract).
CSV_HEAD = (
    "patient",
    "law",
    "sex",
    "body_mass",
    "height",
    "iterations_to_tol_j1",
    "iterations_to_tol_j2",
    "iterations_to_tol_j3",
    "final_max_abs_error",
    "peak_abs_torque",
    "saturated_samples",
)

#: The columns after :data:`CSV_HEAD`: the first trial with every joint within the tolerance,
#: why a run stopped early (empty if it did not), the mismatch of the nominal model (see
#: :func:`torque_mismatch` and :func:`gain_mismatch`) and the patient's deviations.
CSV_TAIL = (
    "iterations_to_tol_all",
    "stopped",
    "torque_mismatch",
    "gain_mismatch",
    "mass_factor_upper_arm",
    "mass_factor_forearm_hand",
    "length_factor_upper_arm",
    "length_factor_forearm_hand",
    "com_shift_upper_arm",
    "com_shift_forearm_hand",
    "strength",
)


def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def cohort_csv(rows: Sequence[dict]) -> str:
    """cohort.csv text: the header :data:`CSV_HEAD` + :data:`CSV_TAIL`, one line per row.

    Parameters
    ----------
    rows : sequence of dict
        One dict per patient and law.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    columns = CSV_HEAD + CSV_TAIL
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row[c]) for c in columns])
    return buf.getvalue()


def read_cohort_csv(path) -> list[dict]:
    """Rows of a cohort.csv, with numbers parsed (``never`` kept as None).

    Parameters
    ----------
    path : str or os.PathLike
        A cohort.csv file.
    """
    rows = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row: dict = dict(raw)
            row["patient"] = int(row["patient"])
            for key in ("body_mass", "height", "final_max_abs_error", "peak_abs_torque"):
                row[key] = float(row[key])
            row["saturated_samples"] = int(row["saturated_samples"])
            for key in [k for k in row if k.startswith("iterations_to_tol")]:
                row[key] = None if row[key] == "never" else int(row[key])
            for key in CSV_TAIL[2:10]:  # the mismatches and the patient's deviations
                if key in row:
                    row[key] = float(row[key])
            rows.append(row)
    return rows


def trials_to_tolerance(rows: Sequence[dict], law: str) -> np.ndarray:
    """Trials until every joint is within tolerance, per patient of ``law`` (inf: never).

    Parameters
    ----------
    rows : sequence of dict
        Cohort rows.
    law : str
        Law name.
    """
    values = [r["iterations_to_tol_all"] for r in rows if r["law"] == law]
    return np.array([np.inf if v in (None, "never") else float(v) for v in values])


def percentile_table(rows: Sequence[dict], laws: Sequence[str], q=(50, 90, 95)) -> str:
    """Markdown: trials to tolerance (all joints) at percentiles ``q`` of the patients, per law.

    A percentile is the smallest number of trials within which that share of the patients
    reached the tolerance (``never`` when fewer did within the run's K trials).

    Parameters
    ----------
    rows : sequence of dict
        Cohort rows (as :func:`read_cohort_csv` gives).
    laws : sequence of str
        Laws, one table row each.
    q : sequence of float
        Percentiles.
    """
    head = "| law | patients | reached | " + " | ".join(f"P{p}" for p in q) + " |"
    lines = [head, "|" + "---|" * (3 + len(q))]
    for law in laws:
        v = trials_to_tolerance(rows, law)
        if not v.size:
            continue
        cells = []
        for p in q:
            x = float(np.percentile(v, p, method="inverted_cdf"))
            cells.append("never" if not math.isfinite(x) else str(int(x)))
        reached = int(np.isfinite(v).sum())
        lines.append(f"| {law} | {v.size} | {reached} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
