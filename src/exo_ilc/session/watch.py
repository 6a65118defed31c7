"""Process trial files as the exoskeleton drops them into an inbox folder.

A file ``NAME.csv`` in the inbox is taken when it is complete: a marker ``NAME.csv.done`` (or
``NAME.done``) exists beside it, or its size and modification time have not changed for
``settle`` seconds. Each complete file is added once (:meth:`Session.add`; a file whose sha256
is already in the session changes nothing, so a restarted watcher does not add anything
twice). The extension is matched without regard to case (``TRIAL.CSV`` is a trial); files
whose name starts with ``.`` or ends in ``.tmp``/``.part``/``.done`` are ignored, and any other
file is named once in the log as not a trial; so is a ``.csv`` entry that is not a regular file
(a folder, a FIFO, a symbolic link: never followed, so a link to a file elsewhere is not read).
The loop runs until Ctrl-C or SIGTERM; a signal
that arrives during an ``add`` lets it finish first.

What happens to a file:

* added, a duplicate, or refused (bad content: one line saying why): handled, never retried
  unless it changes;
* the session is busy (another command holds its lock past the wait) or a file cannot be
  read or written just now (:class:`OSError`): it stays pending and is tried again at the next
  look, the reason logged once;
* anything else going wrong inside the update (a fault of the toolkit): logged as one line
  and the file counted as handled; the watcher carries on with the next file.
"""

from __future__ import annotations

import contextlib
import math
import signal
import stat
import time
from collections.abc import Callable
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.session import Session
from exo_ilc.session.status import printable_name
from exo_ilc.session.store import SessionBusy

__all__ = ["watch", "complete_files", "check_inbox", "check_watch_arguments"]

_IGNORED_SUFFIXES = (".tmp", ".part", ".done")


def _markers(path: Path) -> tuple[Path, Path]:
    return path.with_name(path.name + ".done"), path.with_suffix(".done")


def _is_trial_name(name: str) -> bool:
    return name.lower().endswith(".csv")


def check_watch_arguments(interval: float, settle: float) -> None:
    """Refuse look intervals and settle times that are not finite and positive.

    Parameters
    ----------
    interval : float
        Seconds between two looks at the inbox: finite, > 0.
    settle : float
        Seconds a file must stay unchanged: finite, >= 0.

    Raises
    ------
    ExoIlcInputError
        One line naming the option.
    """
    for name, value, low in (("--interval", interval, "> 0"), ("--settle", settle, ">= 0")):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ExoIlcInputError(f"{name}: {value!r} is not a number") from None
        ok = math.isfinite(v) and (v > 0 if low == "> 0" else v >= 0)
        if not ok:
            raise ExoIlcInputError(f"{name}: must be a finite number {low} (s), got {value!r}")


def complete_files(inbox: Path, seen: dict, settle: float, now: float) -> list[Path]:
    """Trial files of ``inbox`` that are complete now (oldest first).

    Parameters
    ----------
    inbox : Path
    seen : dict
        ``path -> (size, mtime_ns, first_seen)`` kept between calls.
    settle : float
        Seconds a file's size and mtime must stay unchanged without a ``.done`` marker.
    now : float
        ``time.monotonic()``.

    Returns
    -------
    list of Path
    """
    ready = []
    try:
        entries = sorted(inbox.iterdir(), key=lambda p: p.name)
    except FileNotFoundError:
        raise ExoIlcInputError(f"--inbox {inbox}: folder not found") from None
    for p in entries:
        name = p.name
        if name.startswith(".") or not _is_trial_name(name) or _not_regular(p):
            continue
        try:
            st = p.stat()
        except FileNotFoundError:
            continue
        key = (st.st_size, st.st_mtime_ns)
        if any(m.exists() for m in _markers(p)):
            ready.append((st.st_mtime_ns, p))
            continue
        old = seen.get(p)
        if old is None or old[:2] != key:
            seen[p] = (*key, now)
        elif now - old[2] >= settle:
            ready.append((st.st_mtime_ns, p))
    return [p for _, p in sorted(ready, key=lambda x: (x[0], x[1].name))]


def check_inbox(session: Session, inbox) -> Path:
    """The inbox folder, checked: it exists and is not inside the session folder.

    Parameters
    ----------
    session : Session
    inbox : path-like

    Returns
    -------
    Path

    Raises
    ------
    ExoIlcInputError
        No such folder, or one inside the session folder (one line).
    """
    inbox = Path(inbox)
    if not inbox.is_dir():
        raise ExoIlcInputError(f"--inbox {inbox}: folder not found")
    if session.store.holds(inbox):
        raise ExoIlcInputError(
            f"--inbox {inbox}: inside the session folder {session.root}; the exoskeleton's "
            "inbox is a folder of its own"
        )
    return inbox


def watch(
    session: Session,
    inbox,
    interval: float = 0.5,
    settle: float = 2.0,
    log: Callable[[str], None] = print,
    once: bool = False,
    add: Callable | None = None,
    state: dict | None = None,
) -> int:
    """Add complete trial files from ``inbox`` to ``session`` until Ctrl-C or SIGTERM.

    Parameters
    ----------
    session : Session
    inbox : path-like
    interval : float
        Seconds between two looks at the inbox.
    settle : float
        See :func:`complete_files`.
    log : callable
        Receives one line per event.
    once : bool
        Process what is complete now, then return (the settle time is still waited for).
        A file left pending (the session busy) is not counted.
    add : callable, optional
        ``add(path) -> AddResult`` instead of ``session.add`` (a server serializes its adds
        with its page this way).
    state : dict, optional
        Receives ``"signal"``: the number of the signal that stopped the loop (or None).

    Returns
    -------
    int
        Number of files handled (added, duplicates and refused ones).

    Raises
    ------
    ExoIlcInputError
        ``interval`` or ``settle`` not finite and positive, no ``inbox`` folder, or an inbox
        inside the session folder.
    """
    check_watch_arguments(interval, settle)
    inbox = check_inbox(session, inbox)
    seen: dict = {}
    done: dict = {}  # path -> (size, mtime_ns) handled
    said: dict = {}  # path -> the last reason logged for a file left pending or ignored
    pending: set = set()  # files to try again (the session busy, an OSError)
    handled = 0
    stop = {"now": False, "busy": False}
    add = add or session.add
    state = {} if state is None else state
    state["signal"] = None

    def once_per_file(p: Path, text: str) -> None:
        if said.get(p) != text:
            said[p] = text
            log(text)

    with contextlib.suppress(KeyboardInterrupt), _stopped_by_signals(stop, state):
        log(f"watching {inbox} for trials of session {session.root} (Ctrl-C stops)")
        start = time.monotonic()
        while not stop["now"]:
            now = time.monotonic()
            for p, why in _not_trials(inbox):
                once_per_file(p, f"{printable_name(p.name)}: {why}")
            for p in complete_files(inbox, seen, settle, now):
                try:
                    st = p.stat()
                except FileNotFoundError:
                    continue
                if done.get(p) == (st.st_size, st.st_mtime_ns):
                    continue
                if not _add_one(p, add, log, once_per_file, stop):
                    pending.add(p)
                    continue
                said.pop(p, None)
                pending.discard(p)
                done[p] = (st.st_size, st.st_mtime_ns)
                handled += 1
                if stop["now"]:
                    break
            if once and now - start >= settle:
                break
            time.sleep(interval)
    left = f"; {len(pending)} file(s) left pending, not added" if pending else ""
    log(f"stopped watching; {handled} file(s) handled{left}")
    return handled


@contextlib.contextmanager
def _stopped_by_signals(stop: dict, state: dict):
    """SIGINT and SIGTERM set ``stop["now"]`` (and ``state["signal"]``) for the block.

    Outside an add (``stop["busy"]`` false) they also interrupt it (KeyboardInterrupt); an
    add under way is finished first. The handlers before the block are restored after it.
    """

    def on_signal(signum, frame):
        stop["now"] = True
        state["signal"] = signum
        if not stop["busy"]:
            raise KeyboardInterrupt

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in old:
        signal.signal(s, on_signal)
    try:
        yield
    finally:
        for s, h in old.items():
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(s, h)


def _add_one(p: Path, add: Callable, log: Callable, once_per_file: Callable, stop: dict) -> bool:
    """Add one complete file and log what became of it; False: left pending, to retry."""
    name = printable_name(p.name)
    stop["busy"] = True
    try:
        log(add(p).message())
    except SessionBusy as exc:
        once_per_file(p, f"{name}: pending, will retry: {' '.join(str(exc).split())}")
        return False
    except ExoIlcInputError as exc:
        log(f"{name}: refused: {' '.join(str(exc).split())}")
    except OSError as exc:
        once_per_file(p, f"{name}: pending, will retry: {exc}")
        return False
    except Exception as exc:  # a fault of the toolkit must not stop the watcher
        log(f"{name}: not added: internal error {type(exc).__name__}: {exc}")
    finally:
        stop["busy"] = False
    return True


def _not_trials(inbox: Path) -> list[Path]:
    """(entry, why) of ``inbox``'s entries neither trials nor ignored on purpose (logged once)."""
    out = []
    with contextlib.suppress(FileNotFoundError):
        for p in sorted(inbox.iterdir(), key=lambda p: p.name):
            name = p.name
            if name.startswith("."):
                continue
            if _is_trial_name(name):
                why = _not_regular(p)
                if why:
                    out.append((p, f"ignored: {why}; a trial is a regular .csv file"))
            elif p.is_file() and not name.lower().endswith(_IGNORED_SUFFIXES):
                out.append((p, "ignored: a trial is a .csv file"))
    return out


def _not_regular(p: Path) -> str:
    """Why ``p`` is not a trial the inbox takes ("" when it is a regular file, no link)."""
    try:
        st = p.lstat()
    except FileNotFoundError:
        return "gone"
    if stat.S_ISLNK(st.st_mode):
        return "a symbolic link"
    if stat.S_ISDIR(st.st_mode):
        return "a folder"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    return ""
