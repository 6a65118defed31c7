"""OpenSim storage files (``.sto``) written: the one writer beside the reader of ``tables``.

:func:`sto_bytes` lays a table out as OpenSim 4's ``TimeSeriesTable`` reads it (and as
:func:`exo_ilc.io.tables.read_opensim` reads it back): a header of ``key=value`` lines
(``version=1``, ``nRows``, ``nColumns``, ``inDegrees``) ending in ``endheader``, a tab-separated
line of labels starting with ``time``, then one tab-separated row per sample, every number
with 17 significant digits (an exact round trip).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.atomic import atomic_write_bytes

__all__ = ["sto_bytes", "write_sto"]


def sto_bytes(name: str, t, labels, data, in_degrees: bool) -> bytes:
    """An OpenSim ``.sto`` table as bytes.

    Parameters
    ----------
    name : str
        The table's name (the header's first line), one line without ``=``.
    t : (N,) array
        Time (s), ascending.
    labels : sequence of str
        One label per column of ``data`` (no tab, newline or duplicate; not ``time``).
    data : (N, M) array
        The values, finite.
    in_degrees : bool
        The header's ``inDegrees`` (whether the rotational values are in degrees).

    Returns
    -------
    bytes
    """
    t = np.asarray(t, dtype=float)
    data = np.asarray(data, dtype=float).reshape(t.size, -1)
    labels = [str(x) for x in labels]
    if len(labels) != data.shape[1]:
        raise ExoIlcInputError(f"{name}: {len(labels)} labels for {data.shape[1]} columns")
    bad = [x for x in labels if not x or any(c in x for c in "\t\r\n") or x.lower() == "time"]
    if bad or len(set(labels)) != len(labels) or any(c in name for c in "=\r\n"):
        raise ExoIlcInputError(f"{name}: labels must be distinct one-line names, got {labels}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(data))):
        raise ExoIlcInputError(f"{name}: every value must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ExoIlcInputError(f"{name}: time must be strictly ascending")
    lines = [
        name,
        "version=1",
        f"nRows={t.size}",
        f"nColumns={len(labels) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time", *labels]),
    ]
    rows = np.column_stack([t, data])
    lines += ["\t".join(repr(float(v)) for v in row) for row in rows]
    return ("\n".join(lines) + "\n").encode()


def write_sto(path: str | os.PathLike, name: str, t, labels, data, in_degrees: bool) -> Path:
    """Write :func:`sto_bytes` to ``path`` atomically (:func:`atomic_write_bytes`).

    Parameters
    ----------
    path : path-like
        The ``.sto`` file.
    name, t, labels, data, in_degrees
        As :func:`sto_bytes`.

    Returns
    -------
    Path
    """
    return atomic_write_bytes(path, sto_bytes(name, t, labels, data, in_degrees))
