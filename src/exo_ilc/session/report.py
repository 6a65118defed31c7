"""The therapist's page of a session: its data, and the same page as one self-contained file.

:func:`page_data` gathers what the page draws, from the session's records and stored trials
(nothing is computed that the session did not record, except what follows from it):

* the reference and every trial's joint angles (degrees, on the reference grid, thinned to
  at most :data:`MAX_POINTS` samples);
* the error per trial per joint (max |e|, rad) with the tolerance and the assist band
  (:data:`exo_ilc.control.assist.DEFAULT_BAND`);
* every trial's joint torque against the effort limits (measured ``tau*`` when the trial
  logged them, else the torque the controller commanded);
* the robot and patient shares when the torques were measured: robot = the computed torque
  the controller commanded (eq. 9 from the logged motion and the outer input ``u``),
  patient = measured - robot, share = int sum_j |robot_j| / (int sum_j |robot_j| + int sum_j
  |patient_j|);
* each trial's verdict (accepted, rejected with the reason, excluded with the therapist's
  reason) and the next feedforward (``u_ff``, ``tau_ff``);
* each trial's movement measures (range of motion per joint, peak speed, SPARC, LDLJ:
  ``docs/movement-measures.md``), as its record holds them.

The page itself (``page/session.html`` and ``page/session.js``, plain SVG drawn by a small
script: no library, no network) is served live by :mod:`exo_ilc.session.serve` and written
as one file by :func:`write_report` (data and a 3-D playback of the last trial inlined).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from exo_ilc.control.assist import DEFAULT_BAND
from exo_ilc.session.ingest import computed_torque
from exo_ilc.session.playback import session_playback
from exo_ilc.session.recorded import movement_measures

__all__ = [
    "MAX_POINTS",
    "page_data",
    "page_html",
    "trial_signals",
    "version",
    "write_report",
    "last_trial_playback",
]

#: Samples per curve on the page (the grid is thinned evenly, the last sample kept).
MAX_POINTS = 400

_PAGE = Path(__file__).with_name("page")


def _thin(n: int) -> np.ndarray:
    idx = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_POINTS))).astype(int))
    return idx


def _round(x) -> list:
    """An array as nested lists of floats with 6 significant digits (a page, not a record)."""
    a = np.asarray(x, float)
    if a.ndim > 1:
        return [_round(row) for row in a]
    return [float(f"{v:.6g}") if np.isfinite(v) else None for v in a]


def trial_signals(session, record: dict) -> dict:
    """One stored trial on the reference grid, as the page draws it.

    Parameters
    ----------
    session : Session
    record : dict
        The trial's record.

    Returns
    -------
    dict
        ``q_deg`` (n joints lists), ``tau`` (N m), ``robot_share`` (float or None),
        ``tau_source``, ``movement`` (the record's movement measures; for a record older
        than them, computed from the trial: :func:`~exo_ilc.session.recorded.movement_measures`).
    """
    data = session.recorded_trial(record)
    idx = _thin(data.t.size)
    robot = computed_torque(session.model, data.q, data.qd, data.u)
    share = None
    measured = record.get("torque_source") == "measured" and data.tau is not None
    if measured:
        dt = np.gradient(data.t)
        r = float(np.sum(np.abs(robot).sum(axis=1) * dt))
        p = float(np.sum(np.abs(data.tau - robot).sum(axis=1) * dt))
        share = r / (r + p) if r + p > 0 else None
    tau = data.tau if data.tau is not None else robot
    return {
        "q_deg": _round(np.rad2deg(data.q[idx]).T),
        "tau": _round(tau[idx].T),
        "robot_share": share,
        "tau_source": "measured" if measured else "commanded (computed)",
        "movement": record["movement"] if "movement" in record else movement_measures(data),
    }


def page_data(session, cache: dict | None = None) -> dict:
    """Everything the therapist's page draws (JSON-ready).

    Parameters
    ----------
    session : Session
    cache : dict, optional
        ``sha256 -> trial_signals`` kept between calls (a server's).

    Returns
    -------
    dict
    """
    cache = {} if cache is None else cache
    status = session.status()
    records = {r["trial"]: r for r in session.store.records()}
    ref = session.reference
    idx = _thin(ref.t.size)
    ff = session.next_feedforward()
    params = session.meta.get("law_params") or {}
    band = params.get("band", DEFAULT_BAND)
    trials = []
    for row in status.trials:
        rec = records[row.trial]
        if row.sha256 not in cache:
            cache[row.sha256] = trial_signals(session, rec)
        verdict = "accepted" if row.accepted else "rejected"
        if not row.accepted and str(row.reason or "").startswith("kept out"):
            verdict = "kept out"  # departed from its prediction (a push, a spasm)
        if row.excluded is not None:
            verdict = "excluded"
        trials.append(
            {
                "trial": row.trial,
                "file": row.file,
                "verdict": verdict,
                "reason": row.excluded if row.excluded is not None else row.reason,
                "rejected_reason": row.reason,
                "max_abs_error": row.max_abs_error,
                "rms_error": row.rms_error,
                "peak_torque": row.peak_torque,
                "added": rec.get("added"),
                "next_source": row.next_source,
                **cache[row.sha256],
            }
        )
    return {
        "session": str(session.root),
        "name": session.root.name,
        "law": session.law_name,
        "version": version(session),
        "joints": [f"q{j + 1}" for j in range(ref.q.shape[1])],
        "joint_names": [str(x) for x in session.joints],
        "t": _round(ref.t[idx]),
        "q_ref_deg": _round(np.rad2deg(ref.q[idx]).T),
        "tolerance": status.tolerance,
        "band": band if isinstance(band, (int, float)) else float(np.min(band)),
        "effort_limit": [float(x) for x in session.effort_limit],
        "trials": trials,
        "best_trial": status.best_trial,
        "next": {
            "file": status.next_feedforward,
            "source": status.next_source,
            "u_ff": _round(ff.u_ff[idx].T),
            "tau_ff": _round(ff.tau_ff[idx].T),
        },
    }


def version(session) -> str:
    """A token that changes whenever a trial or an exclusion is committed.

    Parameters
    ----------
    session : Session
    """
    counts = []
    for folder in ("records", "exclusions"):
        p = session.root / folder
        counts.append(sum(1 for x in p.iterdir() if x.suffix == ".json") if p.is_dir() else 0)
    return "-".join(map(str, counts))


def page_html(data: dict | None = None, playback: str | None = None) -> str:
    """The page: live (it polls the server) or, given ``data``, self-contained.

    Parameters
    ----------
    data : dict, optional
        :func:`page_data`; inlined, and the page then never asks a server.
    playback : str, optional
        The 3-D playback's HTML (inlined as the frame's ``srcdoc``); default the live
        server's ``/playback``.

    Returns
    -------
    str
    """
    page = (_PAGE / "session.html").read_text()
    script = (_PAGE / "session.js").read_text()
    inline = "null" if data is None else json.dumps(data).replace("<", "\\u003c")
    frame = (
        'src="playback"' if playback is None else f'srcdoc="{html.escape(playback, quote=True)}"'
    )
    title = "exo-ilc session" if data is None else f"exo-ilc session {data['name']}"
    return (
        page.replace("__TITLE__", html.escape(title))
        .replace("__PLAYBACK__", frame)
        .replace("__SCRIPT__", f"<script>var EXO_DATA = {inline};\n{script}</script>")
    )


def write_report(root, html_path) -> Path:
    """Write the session's page as one self-contained HTML file (data and playback inlined).

    Parameters
    ----------
    root : path-like
        The session folder.
    html_path : path-like
        The HTML file to write (atomically), outside every session folder.

    Returns
    -------
    Path

    Raises
    ------
    ExoIlcInputError
        Not a session, or ``html_path`` inside a session folder (nothing is written).
    """
    from exo_ilc.io import atomic_write_bytes, check_outside_session
    from exo_ilc.session.session import Session

    check_outside_session(html_path, "--html")
    session = Session.open(root)
    data = page_data(session)
    playback = last_trial_playback(session)
    path = Path(html_path)
    atomic_write_bytes(path, page_html(data, playback or "<p>no trial yet</p>").encode())
    return path


def last_trial_playback(session) -> str | None:
    """The meshcat playback page of the session's last trial (None before the first).

    Parameters
    ----------
    session : Session
    """
    from exo_ilc.viz.scene import build_playback

    records = session.store.records()
    if not records:
        return None
    data = session_playback(session.root, [records[-1]["trial"]])
    return build_playback(data).static_html()
