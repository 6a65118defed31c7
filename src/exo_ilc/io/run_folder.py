"""Output folders (``--out``) owned by one exo-ilc command: claimed, replaced, finished."""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.atomic import atomic_write_bytes, fsync_directory

__all__ = ["RUN_MARKER", "PREVIOUS_RUN", "RunFolder", "open_run_folder", "read_run_marker"]

#: The marker of a folder written by an exo-ilc command (JSON: kind, files, complete).
RUN_MARKER = ".exo-ilc-run"
#: Where the files of the run being replaced wait until the new run's outputs are written.
PREVIOUS_RUN = ".exo-ilc-previous"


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
        text = json.dumps(
            {"kind": self.kind, "complete": complete, "files": names}, indent=1
        ).encode()
        atomic_write_bytes(self.path / RUN_MARKER, text)

    def finish(self, files) -> None:
        """Record the run's files in the marker and drop the replaced run's files.

        Parameters
        ----------
        files : iterable of path-like
            Every file or folder the run wrote (absolute, or relative to :attr:`path`).
        """
        self._marker(files, complete=True)
        shutil.rmtree(self.path / PREVIOUS_RUN, ignore_errors=True)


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


def open_run_folder(folder: str | os.PathLike, kind: str, option: str = "--out") -> RunFolder:
    """Claim ``folder`` for a new run: create it, or replace the exo-ilc run it holds.

    Parameters
    ----------
    folder : path-like
        The output folder.
    kind : str
        The command ("paper", "compare", "study").
    option : str
        The option that named the folder, for messages.

    Returns
    -------
    RunFolder

    Raises
    ------
    ExoIlcInputError
        ``folder`` exists and is not a folder, or is a non-empty folder that exo-ilc did not
        write (no :data:`RUN_MARKER`): nothing in it is touched.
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
    if folder.is_dir() and any(folder.iterdir()):
        marker = read_run_marker(folder)
        if marker is None:
            raise ExoIlcInputError(
                f"{option} {str(folder)!r}: the folder is not empty and was not written by "
                f"exo-ilc (no {RUN_MARKER}); choose a new or empty folder"
            )
        previous = folder / PREVIOUS_RUN
        if previous.exists():  # left by a run that did not finish: its own previous run
            shutil.rmtree(previous)
        previous.mkdir()
        for name in marker["files"]:
            entry = folder / str(name)
            if Path(name).name != name or name in (RUN_MARKER, PREVIOUS_RUN):
                continue  # only top-level names are ours to move
            if entry.exists() or entry.is_symlink():
                os.replace(entry, previous / name)
        fsync_directory(folder)
    folder.mkdir(parents=True, exist_ok=True)
    run = RunFolder(folder, kind)
    run._marker([], complete=False)
    return run
