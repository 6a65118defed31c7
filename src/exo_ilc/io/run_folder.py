"""Output folders (``--out``) owned by one exo-ilc command: claimed, replaced, finished."""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.atomic import atomic_write_bytes, fsync_directory

__all__ = [
    "RUN_MARKER",
    "PREVIOUS_RUN",
    "SESSION_FILE",
    "RunFolder",
    "check_outside_session",
    "open_run_folder",
    "read_run_marker",
]

#: The marker of a folder written by an exo-ilc command (JSON: kind, complete, files -- the
#: top-level names it wrote -- and entries: every file under them with its size and mtime).
RUN_MARKER = ".exo-ilc-run"
#: Where the files of the run being replaced wait until the new run's outputs are written.
PREVIOUS_RUN = ".exo-ilc-previous"
#: The file that makes a folder a session folder (``exo_ilc.session.store``): no command
#: writes under such a folder except through the session's own store.
SESSION_FILE = "session.json"


@dataclass
class RunFolder:
    """An output folder (``--out``) owned by one exo-ilc command.

    Use :func:`open_run_folder` to get one; call :meth:`finish` once the outputs are written.

    Attributes
    ----------
    path : Path
        The folder.
    kind : str
        The command that writes it ("paper", "compare", "study").
    """

    path: Path
    kind: str

    def _marker(self, files, complete: bool) -> None:
        names = sorted({_top_entry(self.path, f) for f in files} - {RUN_MARKER, PREVIOUS_RUN})
        entries = {rel: list(stamp) for rel, stamp in _walk(self.path, names)}
        doc = {"kind": self.kind, "complete": complete, "files": names, "entries": entries}
        atomic_write_bytes(self.path / RUN_MARKER, json.dumps(doc, indent=1).encode())

    def finish(self, files) -> None:
        """Record the run's files in the marker and drop the replaced run's files.

        Parameters
        ----------
        files : iterable of path-like
            Every file or folder the run wrote (absolute, or relative to :attr:`path`).
        """
        self._marker(files, complete=True)
        shutil.rmtree(self.path / PREVIOUS_RUN, ignore_errors=True)


def _walk(folder: Path, names):
    """(relative path, (size, mtime_ns)) of every file under the top-level ``names``."""
    for name in names:
        top = folder / name
        paths = [top] if top.is_symlink() or not top.is_dir() else sorted(top.rglob("*"))
        for p in paths:
            if p.is_dir() and not p.is_symlink():
                continue
            try:
                st = p.lstat()
            except FileNotFoundError:
                continue
            yield p.relative_to(folder).as_posix(), (st.st_size, st.st_mtime_ns)


def _check_replaceable(folder: Path, marker: dict, option: str, will_write) -> None:
    """Refuse, before anything moves, a run folder holding files exo-ilc did not write."""
    entries = marker.get("entries")
    if isinstance(entries, dict):
        for rel, stamp in _walk(folder, _own_names(marker)):
            if rel not in entries:
                raise ExoIlcInputError(
                    f"{option} {str(folder)!r}: {rel} was not written by exo-ilc; move it out "
                    "of the folder or choose a new one (nothing was changed)"
                )
            if list(stamp) != list(entries[rel]):
                raise ExoIlcInputError(
                    f"{option} {str(folder)!r}: {rel} changed since exo-ilc wrote it; move it "
                    "out of the folder or choose a new one (nothing was changed)"
                )
    if marker.get("complete") is True:
        listed = set(_own_names(marker))
        for name in will_write:
            if name not in listed and ((folder / name).exists() or (folder / name).is_symlink()):
                raise ExoIlcInputError(
                    f"{option} {str(folder)!r}: {name} was not written by exo-ilc and this "
                    "command writes it; move it out of the folder or choose a new one (nothing "
                    "was changed)"
                )


def _own_names(marker: dict) -> list[str]:
    """The marker's top-level names that are safe to move (no paths, not the marker's own)."""
    return [
        str(n)
        for n in marker["files"]
        if isinstance(n, str) and Path(n).name == n and n not in (RUN_MARKER, PREVIOUS_RUN, "..")
    ]


def _top_entry(folder: Path, f) -> str:
    """The top-level name inside ``folder`` of ``f`` (a path under it, or relative to it)."""
    base = Path(os.path.abspath(folder))
    for candidate in (Path(os.path.abspath(f)), Path(os.path.abspath(folder / Path(f)))):
        try:
            return candidate.relative_to(base).parts[0]
        except (ValueError, IndexError):
            continue
    return Path(f).name


def read_run_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of an exo-ilc run folder, or None when ``folder`` is not one.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    dict or None
        ``kind`` (str), ``complete`` (bool), ``files`` (top-level names it wrote).
    """
    path = Path(folder) / RUN_MARKER
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), list):
        return None
    return data


def check_outside_session(path: str | os.PathLike, option: str) -> Path:
    """Refuse an output file that would land inside a session folder.

    Parameters
    ----------
    path : path-like
        The file a command is about to write (``--html``, ``--out``).
    option : str
        The option that named it, for the message.

    Returns
    -------
    Path
        ``path``, unchanged.

    Raises
    ------
    ExoIlcInputError
        ``path`` (its symbolic links followed) is inside a folder holding
        :data:`SESSION_FILE`: one line naming the option and the session; nothing is written.

    Examples
    --------
    >>> import tempfile
    >>> s = Path(tempfile.mkdtemp())
    >>> _ = (s / SESSION_FILE).write_text("{}")
    >>> check_outside_session(s / "records" / "000001.json", "--html")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: --html ...: inside the session folder ...; ...
    """
    path = Path(path)
    target = path.resolve()
    for folder in (target.parent, *target.parent.parents):
        if (folder / SESSION_FILE).is_file():
            raise ExoIlcInputError(
                f"{option} {str(path)!r}: inside the session folder {str(folder)!r}, whose "
                "files only the session's own commands write; choose a path outside it"
            )
    return path


def open_run_folder(
    folder: str | os.PathLike, kind: str, option: str = "--out", will_write=()
) -> RunFolder:
    """Claim ``folder`` for a new run: create it, or replace the exo-ilc run it holds.

    Parameters
    ----------
    folder : path-like
        The output folder.
    kind : str
        The command ("paper", "compare", "study").
    option : str
        The option that named the folder, for messages.
    will_write : iterable of str
        Top-level names the command writes: one that exists and the previous run did not
        write is the user's, and the folder is refused.

    Returns
    -------
    RunFolder

    Raises
    ------
    ExoIlcInputError
        ``folder`` exists and is not a folder, is a session folder, is a non-empty folder that
        exo-ilc did not write (no :data:`RUN_MARKER`), or holds, under the names the previous
        run wrote, a file it did not write or one changed since (a user's notes in
        ``tasks/``), or a file of ``will_write`` that is not the previous run's: one line
        naming it, and nothing in the folder is touched (nothing is created either).
    OSError
        The folder cannot be created or written (the CLI reports it as one line).

    Notes
    -----
    A folder holding a previous run is reused: the files that run's marker lists move into
    ``.exo-ilc-previous/`` inside it (renames, no copies), and are deleted only when the new
    run has written its outputs (:meth:`RunFolder.finish`). A crash in between leaves the new
    run's files, each complete, and the old run intact in ``.exo-ilc-previous/``; old figures
    never sit beside new ones. Files the old run did not write are left alone.

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp()) / "run"
    >>> run = open_run_folder(out, "paper")
    >>> _ = atomic_write_bytes(out / "old.txt", b"1")
    >>> run.finish([out / "old.txt"])
    >>> run = open_run_folder(out, "paper")  # the previous run's files move aside
    >>> sorted(p.name for p in out.iterdir())
    ['.exo-ilc-previous', '.exo-ilc-run']
    >>> run.finish([])
    >>> sorted(p.name for p in out.iterdir())
    ['.exo-ilc-run']
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ExoIlcInputError(f"{option} {str(folder)!r}: exists and is not a folder")
    if (folder / "session.json").exists() or (folder / ".lock").exists():
        raise ExoIlcInputError(
            f"{option} {str(folder)!r}: is a session folder (exo-ilc session); choose another"
        )
    for parent in Path(os.path.abspath(folder)).parents:
        if (parent / "session.json").is_file() and (parent / ".lock").exists():
            raise ExoIlcInputError(
                f"{option} {str(folder)!r}: inside the session folder {str(parent)!r}; "
                "choose another"
            )
    if folder.is_dir() and any(folder.iterdir()):
        marker = read_run_marker(folder)
        if marker is None:
            raise ExoIlcInputError(
                f"{option} {str(folder)!r}: the folder is not empty and was not written by "
                f"exo-ilc (no {RUN_MARKER}); choose a new or empty folder"
            )
        _check_replaceable(folder, marker, option, will_write)
        previous = folder / PREVIOUS_RUN
        if previous.exists():  # left by a run that did not finish: its own previous run
            shutil.rmtree(previous)
        previous.mkdir()
        for name in _own_names(marker):  # only top-level names are ours to move
            entry = folder / name
            if entry.exists() or entry.is_symlink():
                os.replace(entry, previous / name)
        fsync_directory(folder)
    folder.mkdir(parents=True, exist_ok=True)
    run = RunFolder(folder, kind)
    run._marker([], complete=False)
    return run
