"""The session's file formats: feedforward CSV, reference CSV, content hashes.

What ``next_feedforward.csv`` holds is described in :mod:`exo_ilc.session.session`.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.io import csv_bytes, read_csv_table, table_text

__all__ = [
    "N",
    "FEEDFORWARD_COLUMNS",
    "REFERENCE_COLUMNS",
    "Feedforward",
    "read_feedforward",
    "feedforward_bytes",
    "sha256_hex",
    "utc_now",
]

#: Number of joints of a session's arm.
N = 3
#: Columns of ``next_feedforward.csv`` (and of every ``feedforward/ff_*.csv``), exactly.
FEEDFORWARD_COLUMNS = ("t", "u_ff1", "u_ff2", "u_ff3", "tau_ff1", "tau_ff2", "tau_ff3")
#: Columns of ``DIR/reference.csv``: the session's reference with its derivatives.
REFERENCE_COLUMNS = (
    "t",
    *(f"q{j}" for j in (1, 2, 3)),
    *(f"qd{j}" for j in (1, 2, 3)),
    *(f"qdd{j}" for j in (1, 2, 3)),
)


@dataclass(frozen=True)
class Feedforward:
    """A feedforward on the reference grid (the content of a feedforward CSV).

    Attributes
    ----------
    t : (N,) array
        s.
    u_ff : (N, 3) array
        rad/s^2.
    tau_ff : (N, 3) array
        N m.
    name : str
        Session-relative file it came from.
    """

    t: np.ndarray
    u_ff: np.ndarray
    tau_ff: np.ndarray
    name: str = ""


def sha256_hex(raw: bytes) -> str:
    """sha256 of ``raw`` (hex).

    Parameters
    ----------
    raw : bytes
        File content.
    """
    return hashlib.sha256(raw).hexdigest()


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def feedforward_bytes(t, u_ff, tau_ff) -> bytes:
    """A feedforward CSV's bytes (:data:`FEEDFORWARD_COLUMNS`).

    Parameters
    ----------
    t, u_ff, tau_ff : arrays
        The grid (s), u_ff (rad/s^2) and tau_ff (N m), shaped as :class:`Feedforward`'s.
    """
    return csv_bytes(FEEDFORWARD_COLUMNS, np.column_stack([t, u_ff, tau_ff]))


def read_feedforward(path: str | os.PathLike, raw: bytes | None = None) -> Feedforward:
    """Read a feedforward CSV (``next_feedforward.csv`` or ``feedforward/ff_*.csv``).

    Parameters
    ----------
    path : path-like
    raw : bytes, optional
        The file's content when already read (and checked); ``path`` then only names it.

    Returns
    -------
    Feedforward
    """
    text = None if raw is None else table_text(path, raw)
    table = read_csv_table(path, FEEDFORWARD_COLUMNS, text=text)
    d = table.data
    return Feedforward(d[:, 0].copy(), d[:, 1:4].copy(), d[:, 4:7].copy(), Path(path).name)
