"""A session as a playback source: its recorded trials for ``exo-ilc play`` and the page.

The viewer (:mod:`exo_ilc.viz.scene`) plays :class:`~exo_ilc.viz.scene.PlaybackData`, of a
run folder or of a session; it knows no session. This module makes the session's, from
:meth:`Session.recorded_trial <exo_ilc.session.recorded.Recorded.recorded_trial>` (the one
reader of a stored trial with the feedforward it ran, which the therapist's page uses too).
"""

from __future__ import annotations

from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.session import Session

__all__ = ["is_session", "session_playback", "playback_data"]


def is_session(path) -> bool:
    """Whether ``path`` is a session folder (it holds ``session.json``).

    Parameters
    ----------
    path : path-like
    """
    return (Path(path) / "session.json").is_file()


def session_playback(root, trials=None):
    """The recorded trials of a session folder (``exo-ilc session new``), on its grid.

    Parameters
    ----------
    root : path-like
        The session folder.
    trials : iterable of int, optional
        Trial numbers (1-based). Default: every trial.

    Returns
    -------
    exo_ilc.viz.scene.PlaybackData
    """
    from exo_ilc.viz.scene import PlaybackData  # the viewer (meshcat) only when it plays

    session = Session.open(root)
    records = session.store.records()
    if not records:
        raise ExoIlcInputError(f"{session.root}: no trials recorded yet, nothing to play")
    have = [r["trial"] for r in records]
    wanted = have if trials is None else [int(k) for k in trials]
    missing = [k for k in wanted if k not in have]
    if missing:
        raise ExoIlcInputError(
            f"{session.root}: no trial(s) {missing} (the session has 1..{len(have)})"
        )
    q = {k: session.recorded_trial(records[k - 1], records).q for k in wanted}
    ref = session.reference
    urdf = session.store.path(session.meta["arm"]["urdf"])
    return PlaybackData(ref.t, ref.q, q, urdf, "recorded")


def playback_data(path, plant: str | None = None, iterations=None):
    """A run folder (``exo-ilc paper``) or a session folder (``exo-ilc session new``).

    What ``exo-ilc play PATH`` plays: a folder with ``session.json`` is a session (its
    recorded trials; ``iterations`` are trial numbers, ``plant`` must be None), any
    other folder a run (:meth:`PlaybackData.from_run_dir`).

    Parameters
    ----------
    path : path-like
    plant : {"nonlinear", "linearized", "musculoskeletal"}, optional
    iterations : iterable of int, optional

    Returns
    -------
    exo_ilc.viz.scene.PlaybackData
    """
    from exo_ilc.viz.scene import PlaybackData

    if is_session(path):
        if plant is not None:
            raise ExoIlcInputError(
                f"{path}: a session plays its recorded trials; --plant is for runs"
            )
        return session_playback(path, iterations)
    return PlaybackData.from_run_dir(path, plant, iterations)
