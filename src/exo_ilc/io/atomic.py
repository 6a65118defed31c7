"""Durable atomic writes: every file exo-ilc writes goes through :func:`atomic_write_bytes`.

A temporary file in the target's folder, flushed and fsynced, renamed over the target, then the
folder fsynced, so a reader sees either the old or the new file and never half of one.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "fsync_directory", "captured_stderr_fd"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_directory(folder: str | os.PathLike) -> None:
    """fsync a folder so that a rename inside it survives a crash (no-op where unsupported).

    Parameters
    ----------
    folder : path-like
        The folder whose entries changed.
    """
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` naming the target file, not the temporary one (a failed write names none)."""
    if exc.filename == str(path) or exc.errno is None:
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


def atomic_write_bytes(path: str | os.PathLike, data: bytes, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically: temporary file, fsync, rename, fsync the folder.

    Parameters
    ----------
    path : path-like
        Target file; its folder is created when missing.
    data : bytes
        The whole new content.
    durable : bool
        fsync the file and its folder (default). Off only for scratch files.

    Returns
    -------
    Path
        The target path.

    Notes
    -----
    The file gets the mode a plain ``open(path, "w")`` would give (0666 minus the umask), not
    the 0600 of :func:`tempfile.mkstemp`. On any error the temporary file is removed and the
    previous content of ``path``, if any, is left intact; an :class:`OSError` (full disk,
    read-only folder, ...) names ``path``. A target that exists and is not a regular file
    (a folder, ``/dev/full``) is refused with :class:`FileExistsError`.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        # Never rename over a folder or a device (as root, /dev/full would be replaced).
        raise FileExistsError(errno.EEXIST, "exists and is not a regular file", str(path))
    for folder in (path.parent, *path.parent.parents):
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                raise NotADirectoryError(errno.ENOTDIR, "Not a directory", str(folder))
            break
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        named = _naming(exc, path)
        if named is exc:
            raise
        raise named from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            if durable:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        named = _naming(exc, path) if isinstance(exc, OSError) else exc
        if named is exc:
            raise
        raise named from exc
    if durable:
        fsync_directory(path.parent)
    return path


@contextlib.contextmanager
def captured_stderr_fd():
    """Capture what C/C++ code writes to file descriptor 2 (Python's ``sys.stderr`` too).

    urdfdom, inside Pinocchio, prints its parse errors straight to fd 2; wrapped in this, they
    do not precede exo-ilc's own one-line message.

    Yields
    ------
    list of str
        Empty inside the block; holds the captured text (one string) after it.

    Examples
    --------
    >>> with captured_stderr_fd() as text:
    ...     _ = os.write(2, b"from C")
    >>> text
    ['from C']
    """
    out: list[str] = []
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 at all: nothing to capture
        yield out
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield out
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            out.append(sink.read().decode(errors="replace"))
