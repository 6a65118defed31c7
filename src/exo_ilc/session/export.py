"""A session's files as OpenSim storage tables (``exo-ilc session export DIR --sto FOLDER``).

Written (atomically, :func:`exo_ilc.io.sto.write_sto`), labelled by the session's joint names:

- ``reference.sto``: the reference's positions, in degrees (``inDegrees=yes``);
- ``trial_<k>.sto``: each recorded trial's positions as recorded (its own time samples), in
  degrees;
- ``feedforward_<k>.sto``: each feedforward of the session (``k = 0`` the initial one, else the
  one issued after trial k): ``<joint>_u_ff`` (rad/s^2, the learned outer-loop input) and
  ``<joint>_moment`` (N m, tau_ff), ``inDegrees=no`` (the values are in SI units).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.sto import write_sto

__all__ = ["export_sto"]

_FF = re.compile(r"^feedforward/ff_(\d{6})\.csv$")


def export_sto(root, folder) -> list[Path]:
    """Write the session's reference, trials and feedforwards as ``.sto`` files.

    Parameters
    ----------
    root : path-like
        The session folder.
    folder : path-like
        Where the files go (made if missing; files of the same names are replaced).

    Returns
    -------
    list of Path
        The files written: the reference, the trials in order, the feedforwards in order.
    """
    from exo_ilc.session.session import Session

    session = Session.open(root)
    folder = Path(folder)
    if session.store.holds(folder):
        raise ExoIlcInputError(f"--sto: {folder} is inside the session folder")
    joints = list(session.joints)
    ref = session.reference
    tables = [("reference", ref.t, joints, np.degrees(ref.q), True)]  # everything read first
    records = session.records()
    names = [session.meta["initial_feedforward"]]
    for record in records:
        table = session.trial_table(record)
        q = np.column_stack([table.column(f"q{j + 1}") for j in range(len(joints))])
        tables.append(
            (f"trial_{record['trial']:03d}", table.column("t"), joints, np.degrees(q), True)
        )
        if record["next_feedforward"] not in names:
            names.append(record["next_feedforward"])
    labels = [f"{j}_u_ff" for j in joints] + [f"{j}_moment" for j in joints]
    for name in names:
        m = _FF.match(name)
        ff = session.feedforward(name, records)
        data = np.column_stack([ff.u_ff, ff.tau_ff])
        tables.append((f"feedforward_{int(m.group(1)) if m else 0:03d}", ff.t, labels, data, False))
    folder.mkdir(parents=True, exist_ok=True)
    return [write_sto(folder / f"{stem}.sto", stem, *rest) for stem, *rest in tables]
