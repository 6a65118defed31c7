"""The session folder: append-only records, atomic writes, one lock, recovery after a crash.

Layout of a session folder ``DIR``::

    DIR/.lock                       lock file (fcntl.flock), created first by ``new``
    DIR/session.json                what the session is (law, gains, limits, inputs); the
                                    commit point of ``new``, never rewritten
    DIR/inputs/                     the reference and config files as given (unchanged)
    DIR/arm/arm.urdf (+ meshes)     the session's model of the arm
    DIR/reference.csv               the reference on its grid: t, q1..q3, qd1..qd3, qdd1..qdd3
    DIR/trials/<sha256>.csv         every trial file, unchanged, named by its sha256
    DIR/feedforward/ff_<k>.csv      the feedforward issued after trial k (k = 0: before trial 1)
    DIR/records/<k>.json            one record per trial, k = 000001, 000002, ...: the commit
                                    point of ``add``; it names the feedforward it issued and
                                    that file's sha256
    DIR/exclusions/<j>.json         a trial the therapist excluded from the learning (trial,
                                    reason, time, the feedforward the next trial runs);
                                    append-only, its rename the commit point of ``exclude``
    DIR/.server                     held (fcntl.flock) by the session's server, if one runs
    DIR/next_feedforward.csv        a copy of the feedforward the last record names (derived)
    DIR/status.png                  the error per trial (derived, written by ``status``)

Why plain files and not SQLite: the exoskeleton reads ``next_feedforward.csv`` and the raw
trials must be kept as files anyway, so a database would be a second commit domain beside the
files, not a replacement for them. With the files' own protocol there is exactly one commit
point per command -- the atomic rename of ``records/<k>.json`` (temporary file in the same
folder, fsync, rename, fsync of the folder: :func:`exo_ilc.io.atomic_write_bytes`) -- and
everything written before it (trial file, feedforward file) is content that no record names
yet, everything after it (``next_feedforward.csv``, the figure) is derived from the records and
rewritten by the next command (:meth:`SessionStore.recover`). A reader never sees a half
written file, and a SIGKILL at any instant leaves the old or the new state.

Every command holds an exclusive ``fcntl.flock`` on ``DIR/.lock`` for its whole run; a second
command waits up to a bounded time, then stops with :class:`SessionBusy`. The kernel releases
the lock of a killed process. A reader of a session it cannot write (an archived, read-only
folder) takes a shared lock instead, or none when there is no lock file to open.

Trust: every stored file is checked against the sha256 recorded for it when it is read
(:meth:`SessionStore.read_checked`); every name a record or ``session.json`` holds must be a
session-relative name of the layout above, and the session's folders must be real folders,
not symbolic links, so nothing is read or written outside ``DIR``; records and
``session.json`` are checked key by key (:mod:`exo_ilc.session.schema`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import time
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import atomic_write_bytes
from exo_ilc.session.schema import FORMAT, check_meta, check_name, check_record, meta_joints

__all__ = [
    "FORMAT",
    "LOCK_WAIT",
    "SUBFOLDERS",
    "SessionBusy",
    "SessionStore",
]

#: Default bounded wait for the lock (s).
LOCK_WAIT = 30.0

#: The session's folders; each must be a real folder inside ``DIR`` (never a symbolic link).
SUBFOLDERS = ("records", "trials", "feedforward", "arm", "inputs", "exclusions", "predictions")

_RECORD = re.compile(r"^(\d{6})\.json$")
_EXCLUSION_KEYS = {"exclusion": int, "trial": int, "reason": str, "time": str}


class SessionBusy(ExoIlcInputError):
    """Another command holds the session's lock for longer than the bounded wait."""


class SessionStore:
    """Files of one session folder.

    Parameters
    ----------
    root : path-like
        The session folder.
    """

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    # ------------------------------------------------------------------ paths
    @property
    def lock_path(self) -> Path:
        """``DIR/.lock``."""
        return self.root / ".lock"

    @property
    def meta_path(self) -> Path:
        """``DIR/session.json``."""
        return self.root / "session.json"

    @property
    def next_path(self) -> Path:
        """``DIR/next_feedforward.csv``."""
        return self.root / "next_feedforward.csv"

    @property
    def reference_path(self) -> Path:
        """``DIR/reference.csv``."""
        return self.root / "reference.csv"

    def trial_path(self, sha: str) -> Path:
        """Where the trial file with this sha256 is kept.

        Parameters
        ----------
        sha : str
            sha256 of the trial file (hex).
        """
        return self.root / "trials" / f"{sha}.csv"

    def feedforward_name(self, k: int) -> str:
        """Session-relative name of the feedforward issued after trial ``k``.

        Parameters
        ----------
        k : int
            Trial number (1-based).
        """
        return f"feedforward/ff_{k:06d}.csv"

    def path(self, name: str) -> Path:
        """A session-relative name as a path, refused when it could lead outside ``DIR``.

        Parameters
        ----------
        name : str
            Session-relative name (checked by :func:`check_name`).

        Raises
        ------
        ExoIlcInputError
            ``name`` is not a plain relative name, or one of the folders on its way is a
            symbolic link.
        """
        check_name(self.root, "name", name)
        path = self.root
        for part in name.split("/")[:-1]:
            path = path / part
            if path.is_symlink():
                raise ExoIlcInputError(
                    f"{path}: a symbolic link inside the session folder; a session's folders "
                    "must be real folders"
                )
        return self.root / name

    def holds(self, path) -> bool:
        """Whether ``path`` lies inside the session folder (symbolic links resolved).

        Parameters
        ----------
        path : path-like
        """
        inside = Path(os.path.realpath(path))
        root = Path(os.path.realpath(self.root))
        return inside == root or root in inside.parents

    def check_layout(self) -> None:
        """Refuse a session whose folders (:data:`SUBFOLDERS`) are symbolic links or files."""
        for name in SUBFOLDERS:
            p = self.root / name
            if p.is_symlink():
                raise ExoIlcInputError(
                    f"{p}: a symbolic link inside the session folder; a session's folders "
                    "must be real folders"
                )
            if p.exists() and not p.is_dir():
                raise ExoIlcInputError(f"{p}: not a folder")

    def read_checked(self, name: str, sha: str | None) -> bytes:
        """The bytes of a stored file, checked against the sha256 recorded for it.

        Parameters
        ----------
        name : str
            Session-relative name.
        sha : str or None
            The recorded sha256 (hex); None for a file stored before hashes were recorded.

        Raises
        ------
        ExoIlcInputError
            Missing file, or content that does not match ``sha``: one line naming the file.
        """
        path = self.path(name)
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise ExoIlcInputError(f"{path}: not a regular file")
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise ExoIlcInputError(f"{path}: missing from the session folder") from None
        if sha is not None and hashlib.sha256(raw).hexdigest() != sha:
            raise ExoIlcInputError(
                f"{path}: its content does not match the sha256 recorded for it (the file was "
                "changed after the session stored it); restore it from a backup"
            )
        return raw

    def known_hashes(self, meta: dict, records: list[dict]) -> dict:
        """sha256 of every stored file the session recorded one for, by session-relative name.

        Parameters
        ----------
        meta : dict
            The session's metadata (its ``hashes``).
        records : list of dict
            The committed trial records (their ``next_sha256`` and trial ``sha256``).
        """
        out = dict(meta.get("hashes", {}))
        for r in records:
            out[f"trials/{r['sha256']}.csv"] = r["sha256"]
            if r.get("next_sha256"):
                out[r["next_feedforward"]] = r["next_sha256"]
        return out

    # ------------------------------------------------------------------ lock
    def writable(self) -> bool:
        """Whether this process may write the session (its ``.lock`` opens for writing)."""
        try:
            os.close(os.open(self.lock_path, os.O_RDWR))
        except FileNotFoundError:
            return os.access(self.root, os.W_OK)
        except OSError as exc:
            if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
                return False
            raise
        return os.access(self.root, os.W_OK)

    @contextlib.contextmanager
    def lock(self, wait: float = LOCK_WAIT, shared: bool = False):
        """Hold the session's lock (bounded wait, then :class:`SessionBusy`).

        Parameters
        ----------
        wait : float
            Seconds to wait for another command to finish.
        shared : bool
            A reader's shared lock: ``.lock`` is opened read-only, and a folder without a
            lock file it may not create (read-only) is read without one.
        """
        fd = None
        try:
            fd = os.open(self.lock_path, os.O_RDONLY if shared else os.O_RDWR)
        except FileNotFoundError:
            if shared and (self.root / "session.json").is_file():
                yield  # an archived copy without its lock file: nobody writes it
                return
            raise ExoIlcInputError(f"{self.root}: not a session folder (no .lock)") from None
        try:
            deadline = time.monotonic() + max(0.0, float(wait))
            delay = 0.01
            mode = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
            while True:
                try:
                    fcntl.flock(fd, mode | fcntl.LOCK_NB)
                    break
                except OSError as exc:
                    if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                        raise
                if time.monotonic() >= deadline:
                    raise SessionBusy(
                        f"session {self.root} is busy: another command has held its lock for "
                        f"more than {wait:g} s; try again when it has finished"
                    )
                time.sleep(delay)
                delay = min(0.2, delay * 1.5)
            yield
        finally:
            if fd is not None:
                os.close(fd)  # releases the lock

    # ------------------------------------------------------------------ meta
    def read_meta(self) -> dict:
        """``session.json`` (written once by ``new``), checked key by key (:func:`check_meta`)."""
        if self.meta_path.is_symlink():
            raise ExoIlcInputError(f"{self.meta_path}: a symbolic link, not the session's file")
        try:
            meta = json.loads(self.meta_path.read_bytes())
        except FileNotFoundError:
            raise ExoIlcInputError(
                f"{self.root}: not a session (no session.json; create it with "
                "`exo-ilc session new`)"
            ) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ExoIlcInputError(f"{self.meta_path}: not valid JSON: {exc}") from None
        except OSError as exc:
            raise ExoIlcInputError(f"{self.meta_path}: cannot read it: {exc.strerror}") from None
        return check_meta(self.meta_path, meta)

    # ------------------------------------------------------------------ records
    def records(self) -> list[dict]:
        """Every trial record, in order (trial 1, 2, ...).

        Raises
        ------
        ExoIlcInputError
            When the numbering has a gap or a record cannot be read (a damaged folder).
        """
        self.check_layout()
        folder = self.root / "records"
        if not folder.is_dir():
            return []
        n = meta_joints(self.read_meta())  # every per-joint list holds one entry a joint
        numbers = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _RECORD.match(p.name)))
        out = []
        for i, k in enumerate(numbers, start=1):
            path = folder / f"{k:06d}.json"
            if k != i:
                raise ExoIlcInputError(f"{path}: records are numbered with a gap before trial {k}")
            if path.is_symlink() or not path.is_file():
                raise ExoIlcInputError(f"{path}: not a regular file")
            try:
                rec = json.loads(path.read_bytes())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ExoIlcInputError(f"{path}: damaged record: not valid JSON: {exc}") from None
            out.append(check_record(path, rec, k, n))
        return out

    def write_record(self, k: int, record: dict) -> Path:
        """Commit trial ``k``'s record (atomic rename: the commit point of ``add``).

        Parameters
        ----------
        k : int
            Trial number (1-based).
        record : dict
            The trial's record.
        """
        path = self.path(f"records/{k:06d}.json")
        if path.exists():
            raise RuntimeError(f"{path} exists: records are append-only")
        data = json.dumps(record, indent=1, sort_keys=True).encode() + b"\n"
        return atomic_write_bytes(path, data)

    def put_trial(self, sha: str, raw: bytes) -> Path:
        """Keep a trial file unchanged under its sha256 (content-addressed, idempotent).

        Parameters
        ----------
        sha : str
            sha256 of ``raw`` (hex).
        raw : bytes
            The trial file as received.
        """
        path = self.path(f"trials/{sha}.csv")
        if not path.is_file() or path.read_bytes() != raw:
            atomic_write_bytes(path, raw)
        return path

    def commit_trial(self, sha: str, raw: bytes, files: dict, k: int, record: dict) -> None:
        """Write a trial, what it produced and its record -- or nothing, when a write fails.

        The trial file and ``files`` (session-relative name -> bytes) come first, then the
        record (the commit point). When a write fails (a full disk) the files this call
        created are removed again, so a refused add leaves no orphan, and the error goes on.

        Parameters
        ----------
        sha : str
            The trial's sha256.
        raw : bytes
            The trial file.
        files : dict
            Other files to write before the record (feedforward, prediction).
        k : int
            Trial number.
        record : dict
        """
        made = []
        try:
            for name, data in [(f"trials/{sha}.csv", raw), *files.items()]:
                path = self.path(name)
                if not path.exists():
                    made.append(path)
                if name.startswith("trials/"):
                    self.put_trial(sha, raw)
                else:
                    self.put(name, data)
            self.write_record(k, record)
        except OSError:
            for path in made:
                with contextlib.suppress(OSError):
                    path.unlink()
            raise

    def put(self, name: str, data: bytes) -> Path:
        """Write a session-relative file atomically.

        Parameters
        ----------
        name : str
            Session-relative name.
        data : bytes
            File contents.
        """
        return atomic_write_bytes(self.path(name), data)

    # ------------------------------------------------------------------ recovery
    def clean_temporaries(self) -> int:
        """Remove temporary files a killed command left (only while holding the lock)."""
        self.check_layout()
        removed = 0
        kept = ("trials", "feedforward", "records", "exclusions", "predictions")
        for folder in (self.root, *(self.root / d for d in kept)):
            if not folder.is_dir():
                continue
            for p in folder.iterdir():
                if p.name.startswith(".") and p.name.endswith(".tmp"):
                    with contextlib.suppress(FileNotFoundError):
                        p.unlink()
                        removed += 1
        return removed

    def current_feedforward(self, meta: dict, records: list[dict], exclusions=None) -> str:
        """Session-relative name of the feedforward the next trial must run.

        Parameters
        ----------
        meta : dict
            The session's metadata.
        records : list of dict
            The committed trial records.
        exclusions : list of dict, optional
            The exclusions (read from the folder when not given): the last one made after the
            last record names the feedforward instead.
        """
        if exclusions is None:
            exclusions = self.exclusions()
        latest = [x for x in exclusions if x["after_trial"] == len(records)]
        if latest:
            return latest[-1]["next_feedforward"]
        return records[-1]["next_feedforward"] if records else meta["initial_feedforward"]

    # ------------------------------------------------------------------ exclusions
    def exclusions(self) -> list[dict]:
        """Every exclusion, in the order they were made (``DIR/exclusions/<j>.json``).

        Raises
        ------
        ExoIlcInputError
            A damaged exclusion file or a gap in the numbering (one line naming the file).
        """
        folder = self.root / "exclusions"
        if not folder.is_dir():
            return []
        numbers = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _RECORD.match(p.name)))
        out = []
        for i, j in enumerate(numbers, start=1):
            path = folder / f"{j:06d}.json"
            try:
                if j != i:
                    raise ValueError(f"numbered with a gap before {j}")
                x = json.loads(path.read_bytes())
                for key, kind in {**_EXCLUSION_KEYS, "after_trial": int}.items():
                    if not isinstance(x.get(key), kind) or isinstance(x.get(key), bool):
                        raise ValueError(f"key {key!r} missing or not {kind.__name__}")
                check_name(path, "next_feedforward", x.get("next_feedforward"))
            except (ValueError, UnicodeDecodeError, OSError) as exc:
                raise ExoIlcInputError(f"{path}: damaged exclusion: {exc}") from None
            out.append(x)
        return out

    def exclude(self, meta: dict, records: list[dict], trial, reason, when: str) -> dict:
        """Record that ``trial`` is excluded from the learning (only while holding the lock).

        Parameters
        ----------
        meta : dict
            The session's metadata.
        records : list of dict
            The committed trial records.
        trial : int
            Trial number (1-based).
        reason : str
            Why: one line (white space collapsed), not empty.
        when : str
            When (UTC, ISO 8601).

        Returns
        -------
        dict
            The exclusion (with ``"new": False`` when the trial was excluded before).

        Raises
        ------
        ExoIlcInputError
            No such trial, or no reason.
        """
        try:
            k = int(trial)
        except (TypeError, ValueError):
            raise ExoIlcInputError(f"trial {trial!r}: not a trial number") from None
        if not 1 <= k <= len(records):
            raise ExoIlcInputError(
                f"trial {trial!r}: the session has {len(records)} trial(s) (numbered from 1)"
            )
        reason = " ".join(str(reason or "").split())
        if not reason:
            raise ExoIlcInputError(f"trial {k}: --reason: say why the trial is excluded")
        exclusions = self.exclusions()
        for x in exclusions:
            if x["trial"] == k:
                return {**x, "new": False}
        excluded = {x["trial"] for x in exclusions} | {k}
        first = len(records) + 1  # the first of the trailing run of excluded trials
        while first > 1 and first - 1 in excluded:
            first -= 1
        if first <= k:  # nothing after it counts: as if these trials had not happened
            nxt = records[first - 1]["ran_feedforward"]
        else:
            nxt = self.current_feedforward(meta, records, exclusions)
        j = len(exclusions) + 1
        x = {
            "exclusion": j,
            "trial": k,
            "reason": reason,
            "time": when,
            "after_trial": len(records),
            "next_feedforward": nxt,
            "next_sha256": self.known_hashes(meta, records).get(nxt),
        }
        data = json.dumps(x, indent=1, sort_keys=True).encode() + b"\n"
        atomic_write_bytes(self.path(f"exclusions/{j:06d}.json"), data)  # the commit point
        self.recover(meta, records)
        return {**x, "new": True}

    def recover(self, meta: dict, records: list[dict]) -> bool:
        """Bring the derived files in line with the records (after a crash).

        Parameters
        ----------
        meta : dict
            The session's metadata.
        records : list of dict
            The committed trial records.

        Returns
        -------
        bool
            Whether anything had to be rewritten.

        Raises
        ------
        ExoIlcInputError
            The feedforward the records name does not match its recorded sha256 (nothing is
            written).
        """
        changed = self.clean_temporaries() > 0
        name = self.current_feedforward(meta, records)
        want = self.read_checked(name, self.known_hashes(meta, records).get(name))
        try:
            have = self.next_path.read_bytes()
        except FileNotFoundError:
            have = None
        if have != want:
            atomic_write_bytes(self.next_path, want)
            changed = True
        return changed
