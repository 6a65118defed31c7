"""What a session's JSON files must hold: ``session.json`` and ``records/<k>.json``, key by key.

Every name these files hold is a session-relative name (:func:`check_name`): a record edited
to name ``/etc/passwd`` or ``../x`` is refused, never read. A damaged file (a string where a
number belongs, a missing key, a list of errors of another length than the arm's joints) is one
line naming the file and the key.
"""

from __future__ import annotations

import re
from collections.abc import Callable

from exo_ilc import checks
from exo_ilc.errors import ExoIlcInputError

__all__ = ["FORMAT", "check_name", "check_record", "check_meta", "meta_joints"]

#: Format tag of ``session.json``.
FORMAT = "exo-ilc session 1"

_HEX = re.compile(r"^[0-9a-f]{64}$")
_FEEDFORWARD = re.compile(r"^feedforward/ff_\d{6}\.csv$")
_NAME = re.compile(r"^(?:[A-Za-z0-9_][A-Za-z0-9_.-]*/)*[A-Za-z0-9_][A-Za-z0-9_.-]*$")


def check_name(where, key: str, name) -> str:
    """A session-relative name from a record or ``session.json``, checked.

    Parameters
    ----------
    where : path-like
        The file that holds the name, for messages.
    key : str
        Its key, for messages.
    name : object
        The value found.

    Returns
    -------
    str
        ``name``: relative, without ``..``, ``.`` or empty parts.

    Raises
    ------
    ExoIlcInputError
        Any other value (an absolute path, ``../x``, a number ...).
    """
    if not isinstance(name, str) or not _NAME.match(name) or ".." in name.split("/"):
        raise ExoIlcInputError(
            f"{where}: key {key!r}: {name!r} is not a file name inside the session folder"
        )
    return name


def _passes(check) -> Callable[[object], bool]:
    """``check`` of :mod:`exo_ilc.checks` as a yes/no (the message here names file and key)."""

    def ok(value) -> bool:
        try:
            check(value, ("value",))
        except ExoIlcInputError:
            return False
        return True

    return ok


#: Each kind of value these files hold: the check of the one validator, and its words here.
_KINDS = {
    "int": (_passes(checks.number(integer=True)), "an integer"),
    "bool": (_passes(checks.boolean), "true or false"),
    "str": (_passes(checks.string), "a string"),
    "str?": (_passes(checks.optional(checks.string)), "a string or null"),
    "hex": (_passes(checks.matching(_HEX, "a sha256")), "a sha256 (64 hex digits)"),
    "ff": (_passes(checks.matching(_FEEDFORWARD, "a feedforward")), "feedforward/ff_K.csv"),
    "errors": (_passes(checks.vector(lo=0.0)), "a list of finite numbers >= 0, one per joint"),
    "list": (_passes(checks.instance(list, "a list")), "a list"),
    "dict": (_passes(checks.instance(dict, "an object")), "an object"),
    "number": (_passes(checks.number()), "a finite number"),
}

_RECORD_KEYS = {
    "trial": "int",
    "file": "str",
    "sha256": "hex",
    "ran_feedforward": "ff",
    "accepted": "bool",
    "reason": "str?",
    "max_abs_error": "errors",
    "rms_error": "errors",
    "peak_torque": "errors",
    "torque_source": "str",
    "next_feedforward": "ff",
    "next_source": "str",
}

_META_KEYS = {
    "law": "str",
    "law_params": "dict",
    "reference": "dict",
    "arm": "dict",
    "effort_limit": "errors",
    "limits": "dict",
    "tolerance": "number",
    "initial_feedforward": "ff",
}


def _check_keys(path, obj, keys: dict, what: str, n: int | None = None) -> None:
    """Every key of ``keys`` present and of its kind; a per-joint list has ``n`` entries."""
    if not isinstance(obj, dict):
        raise ExoIlcInputError(f"{path}: damaged {what}: not a JSON object")
    first = None
    for key, kind in keys.items():
        if key not in obj:
            raise ExoIlcInputError(f"{path}: damaged {what}: key {key!r} is missing")
        ok, want = _KINDS[kind]
        if kind == "errors":
            want = want if n is None else f"a list of {n} finite numbers >= 0"
            length = len(obj[key]) if isinstance(obj[key], list) else None
            first = length if first is None else first
            ok_length = length == (first if n is None else n)
        else:
            ok_length = True
        if not (ok(obj[key]) and ok_length):
            raise ExoIlcInputError(
                f"{path}: damaged {what}: key {key!r} must be {want}, got {obj[key]!r:.80}"
            )


def meta_joints(meta: dict) -> int:
    """The number of joints of a checked ``session.json``'s arm.

    Parameters
    ----------
    meta : dict
        From :func:`check_meta`.

    Returns
    -------
    int
        ``len(meta["arm"]["joints"])``; 3 for a session that does not list its joints
        (written when every session had the paper's three).
    """
    return len(meta["arm"].get("joints") or (None,) * 3)


_MOVEMENT_KEYS = {
    "range_of_motion": "errors",
    "peak_joint_speed": "errors",
    "peak_speed": "number",
}
_SMOOTHNESS = ("sparc", "ldlj", "ldlj_amplitude")  # a number, or null: no movement


def _check_movement(path, movement, n: int) -> None:
    """A record's ``movement`` (optional: records written before it have none)."""
    if movement is None:
        return
    _check_keys(path, movement, _MOVEMENT_KEYS, "record (key 'movement')", n)
    for key in _SMOOTHNESS:
        value = movement.get(key)
        if value is not None and not _KINDS["number"][0](value):
            raise ExoIlcInputError(
                f"{path}: damaged record: key 'movement.{key}' must be a finite number or "
                f"null, got {value!r:.80}"
            )


def check_record(path, record, k: int, n: int | None = 3) -> dict:
    """Check one trial record key by key (types, names inside the session).

    Parameters
    ----------
    path : path-like
        The record's file, for messages.
    record : object
        The parsed JSON.
    k : int
        The trial number its file name says.
    n : int or None
        The session's number of joints (:func:`meta_joints`; default the paper's 3): every
        per-joint list has that many entries. None: the lists agree with each other.

    Returns
    -------
    dict
        ``record``.

    Raises
    ------
    ExoIlcInputError
        One line naming the file and the key.
    """
    _check_keys(path, record, _RECORD_KEYS, "record", n)
    if record["trial"] != k:
        raise ExoIlcInputError(
            f"{path}: damaged record: key 'trial' is {record['trial']}, the file name says {k}"
        )
    _check_movement(path, record.get("movement"), len(record["max_abs_error"]))
    nxt = record.get("next_sha256")
    if nxt is not None and not _KINDS["hex"][0](nxt):
        raise ExoIlcInputError(f"{path}: damaged record: key 'next_sha256' must be a sha256")
    return record


def check_meta(path, meta) -> dict:
    """Check ``session.json`` key by key (types, names inside the session).

    Parameters
    ----------
    path : path-like
        ``session.json``, for messages.
    meta : object
        The parsed JSON.

    Returns
    -------
    dict
        ``meta``.

    Raises
    ------
    ExoIlcInputError
        One line naming the file and the key.
    """
    if not isinstance(meta, dict):
        raise ExoIlcInputError(f"{path}: damaged session.json: not a JSON object")
    if meta.get("format") != FORMAT:
        raise ExoIlcInputError(f"{path}: format {meta.get('format')!r:.80}, expected {FORMAT!r}")
    _check_keys(path, meta, _META_KEYS, "session.json")
    joints = meta["arm"].get("joints")
    if joints is not None and not (
        isinstance(joints, list) and joints and all(isinstance(j, str) and j for j in joints)
    ):
        raise ExoIlcInputError(
            f"{path}: damaged session.json: key 'arm.joints' must be a list of joint names"
        )
    _check_keys(path, meta, {"effort_limit": "errors"}, "session.json", meta_joints(meta))
    check_name(path, "arm.urdf", meta["arm"].get("urdf"))
    if meta.get("config") is not None:
        check_name(path, "config", meta["config"])
    hashes = meta.get("hashes", {})
    if not isinstance(hashes, dict) or not all(
        _KINDS["hex"][0](v) and isinstance(k, str) for k, v in hashes.items()
    ):
        raise ExoIlcInputError(
            f"{path}: damaged session.json: key 'hashes' must map names to sha256"
        )
    sha = meta["arm"].get("sha256")
    if sha is not None and not _KINDS["hex"][0](sha):
        raise ExoIlcInputError(f"{path}: damaged session.json: key 'arm.sha256' must be a sha256")
    return meta
