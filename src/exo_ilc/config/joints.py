"""Per-joint keys of a scenario for an arm of any number of joints.

The number of joints and their names come from the arm (:func:`arm_joint_names`): the
anthropometric arm of ``[arm] joints`` (3, the paper's, or 7), or the serial chain of
``[arm] urdf``. A per-joint key (:data:`PER_JOINT_KEYS`) takes a list of one number per joint,
in the order of q, a table keyed by joint name, or one number for every joint::

    kp = [10.0, 25.0, 2.0]
    kp = { shoulder_abduction = 10.0, shoulder_flexion = 25.0, elbow_flexion = 2.0 }
    kp = 100.0

A table given over a list changes the joints it names and keeps the others' values.

A per-segment key of ``[nonlinear]`` (:data:`PER_SEGMENT_KEYS`) takes one number or one per
segment of the anthropometric arm (upper arm, forearm + hand; or upper arm, forearm, hand),
as a list or a table keyed by segment name. ``[disturbance]`` takes ``joint1 .. jointN`` or
joint names.

The paper's values are written for its three joints. On an arm of another number of joints
(:func:`adapt_defaults`) a default whose entries are all equal (``q_initial``, ``q_offset``, the
patient's gains) is given to every joint, the others (``q_final``, ``kp``, ``kv``) must be
given by the user, and the paper's eta (eq. 19) is left out: no disturbance unless the file
has one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path

from exo_ilc.checks import number, where
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "PAPER_JOINTS",
    "PER_JOINT_KEYS",
    "PER_SEGMENT_KEYS",
    "joint_values",
    "segment_values",
    "disturbance_table",
    "arm_joint_names",
    "adapt_defaults",
    "tables_over_lists",
    "resolve_joints",
    "disturbance_terms",
]

#: The paper's arm: its three joints are what the shipped values are written for.
PAPER_JOINTS = 3

#: (table, key, may be empty): the scenario keys that hold one number per joint.
PER_JOINT_KEYS = (
    ("reference", "q_initial", False),
    ("reference", "q_final", False),
    ("feedback", "kp", False),
    ("feedback", "kv", False),
    ("nonlinear", "effort_limit", True),
    ("initial_state", "q_offset", False),
    ("patient", "error_gain", False),
    ("patient", "velocity_gain", False),
)
#: The keys of ``[nonlinear]`` that hold one number or one per segment.
PER_SEGMENT_KEYS = ("patient_mass_factor", "patient_length_factor", "patient_com_shift")


def _numbers_check(lo, hi, open_lo, minlen: int, what: str):
    """A check of a number, a list of numbers or a table of them by name (names unchecked)."""
    item = number(lo, hi, open_lo=open_lo)

    def check(value, path):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return item(value, path)
        if isinstance(value, dict):
            return {str(k): item(v, (*path[:-1], f"{path[-1]}.{k}")) for k, v in value.items()}
        if not isinstance(value, list):
            raise ExoIlcInputError(
                f"{where(path)}: expected a number, a list of numbers or a table keyed by "
                f"{what} name, got {value!r}"
            )
        if len(value) < minlen:
            raise ExoIlcInputError(
                f"{where(path)}: an empty list; give one number per {what} (a list, a table "
                f"keyed by {what} name, or one number for every {what})"
            )
        return [item(v, (*path[:-1], f"{path[-1]}[{i}]")) for i, v in enumerate(value)]

    return check


def joint_values(lo=-math.inf, hi=math.inf, open_lo=False, optional=False):
    """A schema check of a per-joint key: a list, a table keyed by joint name, or a number.

    The number of entries and the names are checked against the arm by
    :func:`resolve_joints`.

    Parameters
    ----------
    lo, hi : float
        The range of each entry.
    open_lo : bool
        Whether ``lo`` itself is excluded.
    optional : bool
        Whether an empty list (not set) is allowed.
    """
    return _numbers_check(lo, hi, open_lo, 0 if optional else 1, "joint")


def segment_values(lo, hi):
    """A schema check of a per-segment key: one number, a list, or a table by segment name.

    Parameters
    ----------
    lo, hi : float
        The range of each entry.
    """
    return _numbers_check(lo, hi, False, 1, "segment")


def disturbance_table(terms_check: Callable):
    """A schema check of ``[disturbance]``: ``jointK`` or joint names, each a list of terms.

    Parameters
    ----------
    terms_check : callable
        The check of one joint's list of terms.
    """

    def check(value, path):
        if not isinstance(value, dict):
            raise ExoIlcInputError(f"[{where(path)}] must be a table")
        return {str(k): terms_check(v, (*path, str(k))) for k, v in value.items()}

    return check


@lru_cache(maxsize=32)
def _urdf_joint_names(path: str, stamp: tuple) -> tuple[str, ...]:
    from exo_ilc.dynamics.rigid_body import ArmModel

    return ArmModel.load(path).joint_names  # what the run loads: refused here, not later


def arm_joint_names(arm: Mapping, resolve: Callable[[str], Path]) -> tuple[str, ...]:
    """The joint names of the arm an ``[arm]`` table describes, in the order of q.

    Parameters
    ----------
    arm : mapping
        The ``[arm]`` table (validated).
    resolve : callable
        Turns the ``urdf`` key into a path (relative to the scenario file).

    Returns
    -------
    tuple of str
        From the URDF when ``urdf`` is set (read once per file version), else those of the
        anthropometric arm of ``joints`` joints.
    """
    if arm["urdf"]:
        path = resolve(arm["urdf"])
        try:
            stat = os.stat(path)
        except OSError:
            raise ExoIlcInputError(f"arm.urdf: URDF file not found: {str(path)!r}") from None
        try:
            return _urdf_joint_names(str(path), (stat.st_mtime_ns, stat.st_size))
        except ExoIlcInputError as exc:
            raise ExoIlcInputError(f"arm.urdf: {exc}") from None
    from exo_ilc.arm import arm_from_anthropometry

    return arm_from_anthropometry(joints=arm.get("joints", PAPER_JOINTS)).joint_names


def adapt_defaults(config: dict, n: int) -> dict:
    """The shipped (three-joint) values made the defaults of an arm of ``n`` joints.

    Parameters
    ----------
    config : dict
        The shipped scenario (validated), left unchanged.
    n : int
        The arm's number of joints.

    Returns
    -------
    dict
        ``config`` itself when ``n`` is the paper's 3; else a copy in which a per-joint value
        whose entries are all equal is repeated for every joint, the other per-joint values
        are None (the user must give them) and ``[disturbance]`` is empty.
    """
    if n == PAPER_JOINTS:
        return config
    out = {table: dict(values) for table, values in config.items()}
    for table, key, _ in PER_JOINT_KEYS:
        value = out[table][key]
        if isinstance(value, list) and len(set(value)) <= 1:
            out[table][key] = value[:1] * n
        else:
            out[table][key] = None
    out["disturbance"] = {}
    return out


def tables_over_lists(base: dict, user: dict, names: tuple[str, ...]) -> dict:
    """``base`` with each per-joint list the user overrides by a table turned into a table.

    So that a table naming some joints changes those and keeps the others' defaults.

    Parameters
    ----------
    base : dict
        The defaults (left unchanged).
    user : dict
        The user's keys (validated).
    names : tuple of str
        The arm's joints.

    Returns
    -------
    dict
    """
    out = {table: dict(values) for table, values in base.items()}
    for table, key, _ in PER_JOINT_KEYS:
        value = out[table][key]
        given = user.get(table, {}).get(key)
        if isinstance(given, dict) and isinstance(value, list) and len(value) == len(names):
            out[table][key] = dict(zip(names, value, strict=True))
    given = user.get("disturbance", {})
    if given:  # the user's terms of a joint replace the default's, whichever name either uses
        mine = {_joint_index(key, names) for key in given}
        out["disturbance"] = {
            key: terms
            for key, terms in out["disturbance"].items()
            if key in given or _joint_index(key, names) not in mine
        }
    return out


def _as_list(value, names: tuple[str, ...], key: str, what: str, optional: bool) -> list:
    """``value`` (a number, a list or a table by name) as a list in the order of ``names``."""
    listed = ", ".join(names)
    n = len(names)
    if not isinstance(value, list | dict):
        return [value] * n
    if isinstance(value, dict):
        for name in value:
            if name not in names:
                raise ExoIlcInputError(f"{key}: unknown {what} {name!r} (the arm's: {listed})")
        for name in names:
            if name not in value:
                raise ExoIlcInputError(f"{key}: {what} {name!r} not given (a table names all {n})")
        return [value[name] for name in names]
    if optional and not value:
        return value
    if len(value) != n:
        raise ExoIlcInputError(
            f"{key}: expected {n} entries, one per {what} ({listed}), got {len(value)}"
        )
    return value


def _urdf_patient(key: str, value) -> None:
    """Refuse what only the anthropometric arm can be changed by (a URDF arm's patient)."""
    if isinstance(value, list | dict):
        raise ExoIlcInputError(
            f"nonlinear.{key}: per-segment factors need the anthropometric arm; with arm.urdf "
            "set give one number"
        )
    neutral = 1.0 if key != "patient_com_shift" else 0.0
    if key != "patient_mass_factor" and value != neutral:
        raise ExoIlcInputError(
            f"nonlinear.{key}: only the anthropometric arm can be changed so; with arm.urdf "
            f"set it must be {neutral}"
        )


def resolve_joints(
    config: dict, names: tuple[str, ...], segments: tuple[str, ...] | None, source: str
) -> dict:
    """``config`` with every per-joint and per-segment value a list in the arm's order.

    Parameters
    ----------
    config : dict
        A full scenario configuration (left unchanged).
    names : tuple of str
        The arm's joints, in the order of q.
    segments : tuple of str or None
        The anthropometric arm's segments (None for a URDF arm: one number only).
    source : str
        The file named first in an error.

    Returns
    -------
    dict
        A copy; lists given with the right length are kept as they are.

    Raises
    ------
    ExoIlcInputError
        One line naming the key and the joint (or the count): a wrong length, an unknown or
        missing joint, a paper value not given for an arm of another number of joints.
    """
    out = {table: dict(values) for table, values in config.items()}
    n = len(names)
    unset = [f"{table}.{key}" for table, key, _ in PER_JOINT_KEYS if out[table][key] is None]
    if unset:
        raise ExoIlcInputError(
            f"{source}: {', '.join(unset)}: the arm has {n} joints and the paper's values are "
            f"for its {PAPER_JOINTS}: give {n} each (a list, or a table by joint name)"
        )
    try:
        for table, key, optional in PER_JOINT_KEYS:
            path = f"{table}.{key}"
            out[table][key] = _as_list(out[table][key], names, path, "joint", optional)
        for key in PER_SEGMENT_KEYS:
            value = out["nonlinear"][key]
            if segments is None:
                _urdf_patient(key, value)
            elif isinstance(value, list | dict):  # a number: every segment
                value = _as_list(value, segments, f"nonlinear.{key}", "segment", False)
            out["nonlinear"][key] = value
        from exo_ilc.control.registry import REGISTRY

        spec = REGISTRY.get(out["law"]["type"])
        params = dict(out["law"]["params"])
        for key, value in params.items():
            param = spec.params.get(key) if spec is not None else None
            if isinstance(value, dict) and (param is None or param.numeric):  # not a schedule
                params[key] = _as_list(value, names, f"law.params.{key}", "joint", False)
        out["law"]["params"] = params
        disturbance_terms(out["disturbance"], names)
    except ExoIlcInputError as exc:
        raise ExoIlcInputError(f"{source}: {exc}") from None
    return out


def _joint_index(key: str, names: tuple[str, ...]) -> int:
    """Which joint a ``[disturbance]`` key names (``jointK`` or a joint name)."""
    if key in names:
        return names.index(key)
    if key.startswith("joint") and key[5:].isdigit() and 1 <= int(key[5:]) <= len(names):
        return int(key[5:]) - 1
    raise ExoIlcInputError(
        f"disturbance.{key}: not a joint of the arm (joint1..joint{len(names)}, or one of "
        f"{', '.join(names)})"
    )


def disturbance_terms(table: Mapping, names: tuple[str, ...]) -> list[list]:
    """The terms of each joint of ``[disturbance]`` (``jointK`` or joint names), in q's order.

    Parameters
    ----------
    table : mapping
        The ``[disturbance]`` table.
    names : tuple of str
        The arm's joints.

    Returns
    -------
    list of list
        One (possibly empty) list of terms per joint.
    """
    terms: list = [None] * len(names)
    for key, value in table.items():
        j = _joint_index(key, names)
        if terms[j] is not None:
            raise ExoIlcInputError(
                f"disturbance.{key}: joint {names[j]!r} is given twice (joint{j + 1} and its name)"
            )
        terms[j] = value
    return [t if t is not None else [] for t in terms]
