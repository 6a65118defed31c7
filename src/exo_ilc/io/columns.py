"""Column names of the signals of a joint: numbered (``q1..qN``) or named by joint (``q_<joint>``).

A reader takes the arm's joints (``joints``: their names, or their number when only the
numbered form applies, default the paper's three) and maps a joint-named column onto the
numbered one it stands for (:func:`joint_aliases`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "PAPER_JOINTS",
    "TRIAL_SIGNALS",
    "TRIAL_REQUIRED",
    "TRIAL_OPTIONAL",
    "joint_spec",
    "joint_columns",
    "joint_aliases",
    "trial_columns",
]

#: Number of joints a reader assumes when it is not told the arm's (the paper's arm).
PAPER_JOINTS = 3

#: A trial's optional signals, one column per joint each (besides the required ``q``).
TRIAL_SIGNALS = ("qd", "qdd", "tau", "u")


def joint_spec(joints=None) -> tuple[int, tuple[str, ...] | None]:
    """The number of joints and their names from a reader's ``joints`` argument.

    Parameters
    ----------
    joints : None, int or sequence of str
        None: the paper's :data:`PAPER_JOINTS` joints, numbered columns only; an int: that many
        joints, numbered columns only; names: one joint per name, in the order of q (numbered
        and named columns).

    Returns
    -------
    n : int
    names : tuple of str or None

    Raises
    ------
    ValueError
        No joint, a number below 1, an empty or repeated name.
    """
    if joints is None:
        return PAPER_JOINTS, None
    if isinstance(joints, int | np.integer) and not isinstance(joints, bool):
        if joints < 1:
            raise ValueError(f"joints: at least one joint, got {joints}")
        return int(joints), None
    if isinstance(joints, str) or not isinstance(joints, Sequence):
        raise ValueError(f"joints: a number or a sequence of joint names, got {joints!r}")
    names = tuple(str(name) for name in joints)
    if not names or any(not name for name in names) or len(set(names)) != len(names):
        raise ValueError(f"joints: distinct non-empty names, got {names!r}")
    return len(names), names


def joint_columns(prefix: str, joints=None) -> tuple[str, ...]:
    """The numbered columns of one signal: ``prefix1 .. prefixN``.

    Parameters
    ----------
    prefix : str
        ``q``, ``qd``, ``u_ff`` ...
    joints : None, int or sequence of str
        As :func:`joint_spec` takes it.

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> joint_columns("q", 4)
    ('q1', 'q2', 'q3', 'q4')
    """
    n, _ = joint_spec(joints)
    return tuple(f"{prefix}{k}" for k in range(1, n + 1))


def joint_aliases(prefixes, joints=None) -> dict[str, str]:
    """Joint-named columns and the numbered ones they stand for: ``q_<joint>`` -> ``q<k>``.

    Parameters
    ----------
    prefixes : sequence of str
        The signals (``q``, ``qd`` ...).
    joints : None, int or sequence of str
        As :func:`joint_spec` takes it; without names there is no alias.

    Returns
    -------
    dict of str to str

    Examples
    --------
    >>> joint_aliases(["q"], ["shoulder", "elbow"])
    {'q_shoulder': 'q1', 'q_elbow': 'q2'}
    """
    _, names = joint_spec(joints)
    return {
        f"{prefix}_{name}": f"{prefix}{k}"
        for prefix in prefixes
        for k, name in enumerate(names or (), start=1)
    }


def trial_columns(joints=None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The numbered columns a trial CSV must have, and its optional ones.

    Parameters
    ----------
    joints : None, int or sequence of str
        As :func:`joint_spec` takes it.

    Returns
    -------
    required : tuple of str
        ``t, q1..qN``.
    optional : tuple of str
        ``qd1..qdN, qdd1..qddN, tau1..tauN, u1..uN``.
    """
    optional = tuple(c for p in TRIAL_SIGNALS for c in joint_columns(p, joints))
    return ("t", *joint_columns("q", joints)), optional


#: Columns a trial CSV must have, and the optional ones (the paper's three joints).
TRIAL_REQUIRED, TRIAL_OPTIONAL = trial_columns()
