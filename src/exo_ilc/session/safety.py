"""What a session checks around an update: the proposal as a motion, the trial as predicted.

* **Every proposal is checked as a motion** (:func:`propose`). After the law's update, its
  model of the patient predicts the next trial (:meth:`~exo_ilc.control.base.LearningLaw.
  predicted_error`); the predicted positions ``q_d - e`` must stay inside each joint's range
  (the URDF's limits) and the predicted speeds within its velocity limit. A proposal that
  does not is shortened towards the feedforward the trial ran (half the step, at most
  ``MAX_HALVINGS`` times); if none is safe the update is refused and the session falls back
  (the torque check of the reference follows as before).
* **Every trial is judged against what was predicted for it** (:func:`departure_verdict`).
  With the proposal the session stores the prediction (``predictions/<feedforward>.csv``:
  the expected error and how far a trial may depart from it). A trial whose error departs
  from its prediction by more than twice that spread and more than ``DEPARTURE_FLOOR`` rad
  (a push, a spasm, a cough: something the patient model does not do) is kept out of the
  learning, and the next trial runs the same feedforward again. The therapist can re-admit
  it (``exo-ilc session admit``). The trial that runs the same feedforward again is not
  judged (a push costs one trial, and so does a trial kept out wrongly); one that repeats
  the kept-out trial byte for byte is the patient's own and is learned from.
"""

from __future__ import annotations

import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError, UpdateRefused
from exo_ilc.io import csv_bytes, table_text

__all__ = [
    "MAX_HALVINGS",
    "DEPARTURE_FLOOR",
    "motion_violation",
    "motion_excess",
    "propose",
    "update_bytes",
    "prediction_name",
    "prediction_bytes",
    "read_prediction",
    "departure_verdict",
    "judge",
    "kept_out",
    "admit",
    "stored_prediction",
]

#: Most halvings of a proposal's step before the update is refused as leaving the range.
MAX_HALVINGS = 6
#: A trial departing from its prediction by less than this (rad) is never kept out.
DEPARTURE_FLOOR = 5e-3


def motion_violation(model, ref, e: np.ndarray, allowed=(0.0, 0.0)) -> str | None:
    """Why the motion ``q_d - e`` leaves a joint's range or speed limit, or None.

    Parameters
    ----------
    model : ArmModel
        The session's arm (its URDF limits).
    ref : Reference
    e : (N, n) array
        Expected tracking error (rad).
    allowed : tuple of float
        Excess over the range (rad) and over the speed limit (rad/s) tolerated (what the
        trial that ran showed itself: a proposal is not refused for what it did not cause).

    Returns
    -------
    str or None
    """
    pos, vel, why = motion_excess(model, ref, e)
    if pos > allowed[0] + 1e-9 or vel > allowed[1] + 1e-9:
        return why
    return None


def motion_excess(model, ref, e: np.ndarray):
    """How far the motion ``q_d - e`` leaves the range (rad) and speed limits (rad/s).

    Parameters
    ----------
    model : ArmModel
    ref : Reference
    e : (N, n) array

    Returns
    -------
    tuple
        ``(position excess, speed excess, description of the worst or None)``.
    """
    q = ref.q - e
    qd = np.gradient(q, ref.dt, axis=0)
    m = model.model
    lo, hi, vmax = m.lowerPositionLimit, m.upperPositionLimit, m.velocityLimit
    vmax = np.where(np.isfinite(vmax) & (vmax > 0), vmax, np.inf)
    over = np.maximum(lo - q, q - hi)
    fast = np.abs(qd) - vmax
    pos, vel, why = float(max(over.max(), 0.0)), float(max(fast.max(), 0.0)), None
    names = model.joint_names
    if pos > 0:
        i, j = np.unravel_index(int(np.argmax(over)), over.shape)
        why = (
            f"its predicted motion puts {names[j]} at {q[i, j]:.4g} rad at t = "
            f"{ref.t[i]:.4g} s, outside [{lo[j]:.4g}, {hi[j]:.4g}]"
        )
    elif vel > 0:
        i, j = np.unravel_index(int(np.argmax(fast)), fast.shape)
        why = (
            f"its predicted motion moves {names[j]} at {qd[i, j]:.4g} rad/s at t = "
            f"{ref.t[i]:.4g} s, over its {vmax[j]:.4g} rad/s"
        )
    return pos, vel, why


def propose(law, data, model, ref):
    """The law's update, shortened until its predicted motion is safe.

    Parameters
    ----------
    law : LearningLaw
        The session's law (already told nothing of ``data``).
    data : TrialData
        The trial just run.
    model : ArmModel
    ref : Reference

    Returns
    -------
    tuple
        ``(u_next, prediction, note, info)``: the feedforward (None: refused, ``note`` says
        why), the ``(e, spread)`` expected of it (or None), a note on a shortened step and
        the update's diagnostics (first value of each, as numbers).
    """
    try:  # a law's failure on a non-finite intermediate refuses this update only
        with np.errstate(all="ignore"):
            update = law.update(data)
    except (UpdateRefused, FloatingPointError, np.linalg.LinAlgError, ValueError) as err:
        if isinstance(err, ExoIlcInputError) and "not finite" not in str(err):
            raise
        return None, None, f"update refused: {err}", {}
    u_next = np.asarray(update.u_ff, float)
    info = {k: float(np.ravel(v)[0]) for k, v in (update.info or {}).items() if np.size(v)}
    info = {k: v for k, v in info.items() if np.isfinite(v)}
    if u_next.shape != ref.q.shape or not np.all(np.isfinite(u_next)):
        return None, None, "update refused: the law's update is not finite", info
    ran = np.asarray(data.u_ff, float)
    allowed = motion_excess(model, ref, data.e)[:2]
    scale, first = 1.0, None
    for _ in range(MAX_HALVINGS + 1):
        u = ran + scale * (u_next - ran) if scale < 1 else u_next
        expected = law.predicted_error(u)
        if expected is None:
            return u, None, None, info
        why = motion_violation(model, ref, expected[0], allowed)
        if why is None:
            note = None if scale == 1 else f"step shortened to {scale:g}: {first}"
            return u, expected, note, info
        first = first or why
        scale *= 0.5
    return None, None, f"update refused: every shortened step left the range ({first})", info


def update_bytes(session, data):
    """The session law's update as feedforward bytes, checked as a motion and as torques.

    Parameters
    ----------
    session : Session
    data : TrialData
        The trial just run.

    Returns
    -------
    tuple
        ``(bytes, prediction, None, info)``, or ``(None, None, why, info)`` when refused;
        ``info`` holds the update's diagnostics and, for a shortened step, ``"note"``.
    """
    from exo_ilc.session.formats import feedforward_bytes
    from exo_ilc.session.providers import single_threaded

    law = session.law
    with single_threaded():  # the same sums in every process, and no threads to wait for
        u_next, expected, note, info = propose(law, data, session.model, session.reference)
    if u_next is None:
        return None, None, note, info
    tau_next = session.tau_ff(u_next)
    bad = session.torque_violation(tau_next)
    if bad:
        return None, None, f"update refused: {bad}", info
    if note:
        info["note"] = note
    return feedforward_bytes(session.reference.t, u_next, tau_next), expected, None, info


def prediction_name(feedforward_name: str) -> str:
    """Session-relative name of the prediction stored with a feedforward.

    Parameters
    ----------
    feedforward_name : str
        e.g. ``feedforward/ff_000003.csv``.
    """
    return "predictions/" + feedforward_name.rsplit("/", 1)[-1]


def prediction_bytes(t, expected) -> bytes:
    """A prediction CSV: ``t, e1..en`` and the spread as the column ``spread`` (constant).

    Parameters
    ----------
    t : (N,) array
    expected : tuple
        ``(e, spread)`` as :meth:`~exo_ilc.control.base.LearningLaw.predicted_error` gives.
    """
    e, spread = expected
    n = e.shape[1]
    cols = ["t", *(f"e{j + 1}" for j in range(n)), "spread"]
    return csv_bytes(cols, np.column_stack([t, e, np.full(len(t), float(spread))]))


def read_prediction(path, raw: bytes, n: int):
    """``(e, spread)`` from a prediction CSV's bytes.

    Parameters
    ----------
    path : path-like
        For messages.
    raw : bytes
    n : int
        Joints.
    """
    data = _prediction_numbers(str(path), raw, n)  # an add reads the same one twice
    return data[:, 1 : n + 1].copy(), float(data[0, n + 1])


@lru_cache(maxsize=2)
def _prediction_numbers(path: str, raw: bytes, n: int) -> np.ndarray:
    lines = table_text(path, raw).splitlines()
    want = ["t", *(f"e{j + 1}" for j in range(n)), "spread"]
    if not lines or lines[0].strip().split(",") != want:
        raise ExoIlcInputError(f"{path}: not a prediction of {n} joints")
    return np.array([[float(x) for x in line.split(",")] for line in lines[1:] if line])


def departure_verdict(data, expected) -> tuple[str | None, float]:
    """Why a trial departs from its prediction too far to learn from, and by how much.

    Parameters
    ----------
    data : TrialData
    expected : tuple or None
        ``(e, spread)`` stored with the feedforward the trial ran.

    Returns
    -------
    tuple
        ``(reason or None, departure in rad)`` (departure nan without a prediction).
    """
    if expected is None:
        return None, float("nan")
    e, spread = expected
    if e.shape != data.e.shape:
        return None, float("nan")
    gap = np.abs(data.e - e)
    departure = float(gap.max())
    if departure > max(2.0 * spread, DEPARTURE_FLOOR):
        k, j = np.unravel_index(int(np.argmax(gap)), gap.shape)
        return (
            f"kept out: departs from the predicted error by {departure:.3g} rad (joint "
            f"{j + 1}, t = {data.t[k]:.4g} s; a normal trial within {2 * spread:.3g}): a push, "
            "a spasm or a cough; re-admit with exo-ilc session admit"
        ), departure
    return None, departure


def kept_out(record: dict) -> bool:
    """Whether a record's trial was kept out of the learning as departing from its prediction.

    Parameters
    ----------
    record : dict
    """
    return str(record.get("reason") or "").startswith("kept out")


def judge(store, ran_name: str, records: list[dict], data, repeat: bool = False):
    """:func:`departure_verdict` against the prediction stored with ``ran_name`` (checked).

    Parameters
    ----------
    store : SessionStore
    ran_name : str
        The feedforward the trial ran.
    records : list of dict
        The session's records.
    data : TrialData
    repeat : bool
        The trial repeats one kept out (the same departure again: the patient's own, kept).
        A trial that ran the feedforward of the trial kept out before it is not judged
        either: a push costs one trial, and so does a trial kept out wrongly.

    Returns
    -------
    tuple
        As :func:`departure_verdict`.
    """
    if repeat or (records and kept_out(records[-1]) and records[-1]["ran_feedforward"] == ran_name):
        return None, float("nan")  # the second trial of a kept-out feedforward is not judged
    return departure_verdict(data, stored_prediction(store, ran_name, records))


def stored_prediction(store, ran_name: str, records: list[dict]):
    """The ``(e, spread)`` stored with feedforward ``ran_name`` (sha256-checked), or None.

    Parameters
    ----------
    store : SessionStore
    ran_name : str
    records : list of dict
    """
    made = [r for r in records if r["next_feedforward"] == ran_name]
    sha = made[-1].get("next_prediction_sha256") if made else None
    if sha is None:
        return None
    name = prediction_name(ran_name)
    raw = store.read_checked(name, sha)
    n = len(records[0]["max_abs_error"]) if records else 0
    return read_prediction(store.path(name), raw, n)


def admit(session, trial: int):
    """Re-admit a trial kept out as departing from its prediction: learn from it after all.

    The therapist's decision that the trial was the patient, not an accident. The trial's
    stored file is added again (as the same trial repeated, see :func:`judge`): its update is
    computed and the next feedforward written. Only the last trial can be re-admitted (the
    next trial is still to run the feedforward it ran).

    Parameters
    ----------
    session : Session
    trial : int
        Trial number (1-based).

    Returns
    -------
    AddResult
    """
    records = session.records()
    if not 1 <= trial <= len(records):
        raise ExoIlcInputError(f"trial {trial}: the session has trials 1 to {len(records)}")
    record = records[trial - 1]
    if not kept_out(record):
        raise ExoIlcInputError(
            f"trial {trial} was not kept out as departing from its prediction "
            f"({record.get('reason') or 'it was accepted'})"
        )
    if trial != len(records):
        raise ExoIlcInputError(
            f"trial {trial}: only the last trial ({len(records)}) can be re-admitted"
        )
    raw = session.store.read_checked(f"trials/{record['sha256']}.csv", record["sha256"])
    with tempfile.TemporaryDirectory() as tmp:  # add reads trials from outside the folder
        copy = Path(tmp) / Path(record["file"]).name
        copy.write_bytes(raw)
        return session.add(copy)
