"""The session's file formats: feedforward CSV, reference CSV, content hashes.

What ``next_feedforward.csv`` holds is described in :mod:`exo_ilc.session.session`. Both files
have one column per joint of the session's arm, numbered: ``u_ff1..u_ffN``, ``tau_ff1..tau_ffN``
(``t,u_ff1,u_ff2,u_ff3,tau_ff1,tau_ff2,tau_ff3`` for the paper's arm), so that an
exoskeleton's controller reads a fixed layout whatever the joints are called; the readers also
take the joint-named form (``u_ff_<joint>``) when given the joints' names.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.io import (
    PAPER_JOINTS,
    csv_bytes,
    joint_aliases,
    joint_columns,
    read_csv_table,
    table_text,
)
from exo_ilc.reference import Reference
from exo_ilc.session.parsed import cached_table

__all__ = [
    "N",
    "FEEDFORWARD_COLUMNS",
    "REFERENCE_COLUMNS",
    "feedforward_columns",
    "reference_columns",
    "Feedforward",
    "read_feedforward",
    "feedforward_bytes",
    "reference_bytes",
    "read_session_reference",
    "sha256_hex",
    "utc_now",
]

#: Number of joints of the paper's arm, the default of every function here (a session's own
#: is its arm's: ``len(session.model.joint_names)``).
N = PAPER_JOINTS


def feedforward_columns(joints=N) -> tuple[str, ...]:
    """Columns of a feedforward CSV: ``t, u_ff1..u_ffN, tau_ff1..tau_ffN``.

    Parameters
    ----------
    joints : int or sequence of str
        The arm's joints, their number or names (:func:`exo_ilc.io.joint_spec`).

    Examples
    --------
    >>> feedforward_columns(2)
    ('t', 'u_ff1', 'u_ff2', 'tau_ff1', 'tau_ff2')
    """
    return ("t", *joint_columns("u_ff", joints), *joint_columns("tau_ff", joints))


def reference_columns(joints=N) -> tuple[str, ...]:
    """Columns of a session's ``reference.csv``: ``t, q1..qN, qd1..qdN, qdd1..qddN``.

    Parameters
    ----------
    joints : int or sequence of str
        The arm's joints, their number or names (:func:`exo_ilc.io.joint_spec`).
    """
    return ("t", *(c for p in ("q", "qd", "qdd") for c in joint_columns(p, joints)))


#: Columns of ``next_feedforward.csv`` (and of every ``feedforward/ff_*.csv``) of the paper's
#: arm, exactly (:func:`feedforward_columns` for another number of joints).
FEEDFORWARD_COLUMNS = feedforward_columns(N)
#: Columns of ``DIR/reference.csv`` of the paper's arm: the reference with its derivatives.
REFERENCE_COLUMNS = reference_columns(N)


@dataclass(frozen=True)
class Feedforward:
    """A feedforward on the reference grid (the content of a feedforward CSV).

    Attributes
    ----------
    t : (N,) array
        s.
    u_ff : (N, n) array
        rad/s^2, one column per joint.
    tau_ff : (N, n) array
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
    """A feedforward CSV's bytes (:func:`feedforward_columns` of u_ff's number of columns).

    Parameters
    ----------
    t, u_ff, tau_ff : arrays
        The grid (s), u_ff (rad/s^2) and tau_ff (N m), shaped as :class:`Feedforward`'s.
    """
    u_ff, tau_ff = (np.asarray(x, float).reshape(len(t), -1) for x in (u_ff, tau_ff))
    if u_ff.shape != tau_ff.shape:
        raise ValueError(f"feedforward_bytes: u_ff {u_ff.shape} and tau_ff {tau_ff.shape}")
    return csv_bytes(feedforward_columns(u_ff.shape[1]), np.column_stack([t, u_ff, tau_ff]))


def _columns_of(table, names) -> np.ndarray:
    return np.stack([table.column(c) for c in names], axis=1)


def read_feedforward(path: str | os.PathLike, raw: bytes | None = None, joints=N) -> Feedforward:
    """Read a feedforward CSV (``next_feedforward.csv`` or ``feedforward/ff_*.csv``).

    Parameters
    ----------
    path : path-like
    raw : bytes, optional
        The file's content when already read (and checked); ``path`` then only names it.
    joints : int or sequence of str
        The session's joints, their number or names (names also accept ``u_ff_<joint>``).

    Returns
    -------
    Feedforward
    """
    text = None if raw is None else table_text(path, raw)
    aliases = joint_aliases(("u_ff", "tau_ff"), joints)

    def read():
        return read_csv_table(path, feedforward_columns(joints), text=text, aliases=aliases)

    table = read() if text is None else cached_table(path, text, f"feedforward {joints!r}", read)
    return Feedforward(
        table.column("t").copy(),
        _columns_of(table, joint_columns("u_ff", joints)),
        _columns_of(table, joint_columns("tau_ff", joints)),
        Path(path).name,
    )


def reference_bytes(ref: Reference) -> bytes:
    """A session's ``reference.csv`` bytes: :func:`reference_columns` of the reference's joints.

    Parameters
    ----------
    ref : Reference
    """
    return csv_bytes(reference_columns(ref.n), np.column_stack([ref.t, ref.q, ref.qd, ref.qdd]))


def read_session_reference(path, raw: bytes | None = None, joints=N) -> Reference:
    """Read a session's ``reference.csv`` (:func:`reference_columns`).

    Parameters
    ----------
    path : path-like
    raw : bytes, optional
        The file's content when already read (and checked); ``path`` then only names it.
    joints : int or sequence of str
        The session's joints, their number or names.

    Returns
    -------
    Reference
        Named ``session``.
    """
    text = None if raw is None else table_text(path, raw)

    def read():
        return read_csv_table(path, reference_columns(joints), text=text)

    table = read() if text is None else cached_table(path, text, f"reference {joints!r}", read)
    q, qd, qdd = (_columns_of(table, joint_columns(p, joints)) for p in ("q", "qd", "qdd"))
    return Reference(table.column("t"), q, qd, qdd, name="session")
