"""The numbers of a session's stored tables, parsed once: ``DIR/cache/<key>.f8``.

A new process per ``session add`` reads the stored trials and feedforwards it learns from
again and again (the increment law replays every trial, so an add at trial 20 reads 20 trials
and their feedforwards): parsing a 3001-row CSV of 17-digit numbers takes 20-30 ms, reading
its binary copy well under one. The stored files never change (``trials/<sha256>.csv``,
``feedforward/ff_<k>.csv``, each checked against its recorded sha256 before it is parsed), so
their parse is kept beside them (and that of ``reference.csv``, whose sha256 the session
records; a trial's from the parse of the file it came in as, :func:`keep_parse`):

* the key is the sha256 of what the parse depends on -- the file's text, which reader, the
  joints -- so a copy is never used for another text or another reading of it;
* the copy is one JSON header line (columns, shape, first data line, the joint-named labels,
  and the sha256 of the numbers) and the numbers as little-endian float64; a copy whose
  numbers do not match their sha256, or that does not read, is parsed again and rewritten;
* it is written atomically (temporary file, rename), and not at all when the folder cannot
  be written (an archived session): the parse is then the file's, as before.

The numbers are those the parse gave, bit for bit, so an add, ``watch`` and ``serve`` compute
the same feedforward with or without the copies. ``DIR/cache/`` can be deleted at any time.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from exo_ilc import io as exo_io
from exo_ilc.io import MAX_TABLE_BYTES, Table, atomic_write_bytes

__all__ = ["CACHE", "cached_table", "keep_parse", "read_trial_csv", "trial_reader"]

#: The session-relative folder of the parsed copies.
CACHE = "cache"
#: The stored tables whose parse is kept: the folders of files that never change ...
_STORED = ("trials", "feedforward")
#: ... and the session's own files that never change (their sha256 is in session.json).
_STORED_FILES = ("reference.csv",)
_VERSION = "1"


def _cache_folder(path) -> Path | None:
    """``DIR/cache`` when ``path`` is a stored table of session ``DIR``, else None."""
    p = Path(path)
    root = p.parent.parent if p.parent.name in _STORED else p.parent
    if p.parent.name not in _STORED and p.name not in _STORED_FILES:
        return None
    if not (root / "session.json").is_file():
        return None
    folder = root / CACHE
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        return None
    return folder


def _load(file: Path, path) -> Table | None:
    try:
        raw = file.read_bytes()
        head, _, body = raw.partition(b"\n")
        doc = json.loads(head)
        rows, cols = doc["shape"]
        if hashlib.sha256(body).hexdigest() != doc["sha256"] or len(body) != 8 * rows * cols:
            return None
        data = np.frombuffer(body, dtype="<f8").reshape(rows, cols).astype(float)
        return Table(tuple(doc["columns"]), data, int(doc["first_line"]), str(path), doc["labels"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _store(file: Path, table: Table) -> None:
    body = np.ascontiguousarray(table.data, dtype="<f8").tobytes()
    head = {
        "columns": list(table.columns),
        "shape": list(table.data.shape),
        "first_line": table.first_line,
        "labels": dict(table.labels),
        "sha256": hashlib.sha256(body).hexdigest(),
    }
    with contextlib.suppress(OSError):  # a read-only session: no copy, nothing else changes
        atomic_write_bytes(file, json.dumps(head).encode() + b"\n" + body, durable=False)


def _key(text: str, reader: str) -> str:
    return hashlib.sha256(f"{_VERSION}\n{reader}\n{text}".encode()).hexdigest()


def keep_parse(path, text: str, reader: str, table: Table) -> None:
    """Keep the parse of a stored file that was parsed before it was stored.

    A trial is parsed when it comes in (from the inbox), then stored unchanged: its parse is
    the stored copy's, so the next process reads its numbers instead of parsing it again.

    Parameters
    ----------
    path : path-like
        The stored file (as for :func:`cached_table`; any other path: nothing is kept).
    text : str
        Its text, the one ``table`` was parsed from.
    reader : str
        As for :func:`cached_table` (:func:`trial_reader` for a trial).
    table : Table
        The parse.
    """
    folder = _cache_folder(path)
    if folder is not None:
        _store(folder / f"{_key(text, reader)}.f8", table)


def trial_reader(joints) -> str:
    """The ``reader`` of a trial's parse (:func:`read_trial_csv`) for the session's joints.

    Parameters
    ----------
    joints : None, int or sequence of str
    """
    return f"trial {joints!r}"


def cached_table(path, text: str, reader: str, read: Callable[[], Table]) -> Table:
    """``read()``, or the copy of its result kept for the same text and reader.

    Parameters
    ----------
    path : path-like
        The stored file (``DIR/trials/<sha256>.csv``, ``DIR/feedforward/ff_<k>.csv``); any
        other path is simply read.
    text : str
        Its text, as ``read`` parses it.
    reader : str
        What else the parse depends on (which reader, the joints), part of the key.
    read : callable
        ``read() -> Table``, the parse (its refusals are raised as they are).

    Returns
    -------
    Table
        Its ``source`` is ``path``.
    """
    folder = _cache_folder(path)
    if folder is None:
        return read()
    file = folder / f"{_key(text, reader)}.f8"
    table = _load(file, path)
    if table is None:
        table = read()
        _store(file, table)
    return table


def read_trial_csv(path, max_bytes: int = MAX_TABLE_BYTES, text: str | None = None, joints=None):
    """:func:`exo_ilc.io.read_trial_csv`, its parse of a stored trial kept (:func:`cached_table`).

    Parameters
    ----------
    path : path-like
    max_bytes : int
    text : str, optional
        The file's text when already read (and checked); only then is a copy used.
    joints : None, int or sequence of str

    Returns
    -------
    Table
    """
    if text is None:
        return exo_io.read_trial_csv(path, max_bytes, text, joints)
    return cached_table(
        path,
        text,
        trial_reader(joints),
        lambda: exo_io.read_trial_csv(path, max_bytes, text, joints),
    )
