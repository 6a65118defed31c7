"""Measured trial data before identification: finiteness checks and zero-phase derivatives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = ["MeasuredTrial", "check_finite", "most_redundant", "zero_phase_derivatives"]


@dataclass
class MeasuredTrial:
    """One trial as the identification holds it.

    Attributes
    ----------
    t, q, qd, qdd, tau : arrays
        Time grid (N,), positions, velocities, accelerations and joint torques (N, n).
    F : (S, n, p) array or None
        Joint-model columns at the fitted samples (:func:`~exo_ilc.dynamics.joint_models.
        joint_columns`), None without a joint model.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    F: np.ndarray | None = None


def most_redundant(trials) -> int:
    """Index of the older of the two trials whose trajectories are closest (RMS of q).

    Trials that move alike carry no information about the model once the repeating
    disturbance is removed; the ones that differ must stay.

    Parameters
    ----------
    trials : sequence of MeasuredTrial
    """
    best, drop = np.inf, 0
    for a in range(len(trials)):
        for b in range(a + 1, len(trials)):
            d = float(np.sqrt(np.mean((trials[a].q - trials[b].q) ** 2)))
            if d < best:
                best, drop = d, a
    return drop


def check_finite(name: str, x: np.ndarray, columns: tuple[str, ...] | None = None) -> None:
    """Refuse NaN/Inf, naming the first bad sample and column.

    Parameters
    ----------
    name : str
        Signal name used in the message (e.g. ``"q"``).
    x : (N, n) array
    columns : tuple of str, optional
        Column names (default ``name1``, ``name2``, ...).

    Raises
    ------
    ExoIlcInputError
    """
    bad = ~np.isfinite(x)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        col = columns[j] if columns else f"{name}{j + 1}"
        raise ExoIlcInputError(
            f"trial data {name!r}: {x[k, j]} at sample {int(k)}, column {col!r} "
            "(NaN and Inf cannot be identified from)"
        )


def zero_phase_derivatives(t, q, window: float = 0.05, order: int = 4):
    """Smoothed q and its first two derivatives by a Savitzky-Golay filter (zero phase).

    Parameters
    ----------
    t : (N,) array
        Uniform time grid (s).
    q : (N, n) array
        Measured positions (rad).
    window : float
        Filter window (s); rounded to an odd number of samples >= order + 3.
    order : int
        Polynomial order.

    Returns
    -------
    q_s, qd, qdd : (N, n) arrays
        Positions, velocities, accelerations; the window is centred (no phase lag) and the
        ends are fitted by the polynomial of the first/last window (``mode="interp"``).

    Notes
    -----
    Differentiating twice amplifies white noise of sigma by about
    ``sigma / dt^2 * sqrt(C / w^5)`` (w the window in samples): for sigma = 1e-4 rad at
    1 ms and a 51-sample window, roughly 0.3 rad/s^2 rms, against 100 rad/s^2 for plain
    central differences.
    """
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    dt = float(t[1] - t[0])
    w = int(round(window / dt)) | 1
    w = max(w, order + 3 | 1)
    if w > q.shape[0]:
        raise ExoIlcInputError(
            f"trial has {q.shape[0]} samples, fewer than the derivative filter's window ({w})"
        )
    from scipy.signal import savgol_filter  # slow to import: on first use

    qs = savgol_filter(q, w, order, deriv=0, axis=0, mode="interp")
    qd = savgol_filter(q, w, order, deriv=1, delta=dt, axis=0, mode="interp")
    qdd = savgol_filter(q, w, order, deriv=2, delta=dt, axis=0, mode="interp")
    return qs, qd, qdd
