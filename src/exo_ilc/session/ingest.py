"""What a recorded trial must satisfy before it enters a session, and its signals on the grid.

The checks of a trial (positions within the joints' limits, coverage of the reference, gaps,
finite and physically possible values) and of a session's reference (uniform sampling, joint
limits) live here; :meth:`exo_ilc.session.session.Session.add` calls them in order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from exo_ilc.control.base import TrialData
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import MAX_TABLE_BYTES
from exo_ilc.reference import Reference

__all__ = [
    "SessionLimits",
    "check_reference_limits",
    "check_positions",
    "check_trial_values",
    "on_grid",
    "computed_torque",
    "torque_violation",
    "growth_verdict",
    "trial_data",
    "trial_summary",
]


@dataclass(frozen=True)
class SessionLimits:
    """What a trial must satisfy and when a trial does not advance the session.

    Attributes
    ----------
    growth_factor : float
        A trial whose worst max |e| exceeds this factor times the best trial's does not
        advance the session (default 2).
    growth_floor : float
        ... unless it is at or below this many rad (default 1e-3: a trial within the usual
        tolerance is never refused for growth; the errors of a converged session chatter).
    position_margin : float
        Recorded positions may exceed the URDF's joint limits by this much (rad, default
        0.05, about 3 degrees) before the trial is refused.
    max_gap_samples : float
        Longest allowed step between two recorded samples, in reference sample times
        (default 5: 5 ms at 1 kHz).
    rate_tolerance : float
        A trial whose median step is within this fraction of the reference's (default 0.01)
        counts as sampled at the reference's rate: samples that fall on the reference grid are
        used as they are, others are interpolated linearly. Any other rate is resampled onto
        the grid by cubic spline interpolation (``scipy.interpolate.make_interp_spline``,
        k = 3) of every column.
    max_file_bytes : int
        Largest trial or reference file (default 128 MiB).
    max_speed : float
        Largest |qd| a trial may record (rad/s, default 50: several times the fastest
        voluntary arm movement; beyond it the column is in other units or garbage).
    max_acceleration : float
        Largest |qdd| and |u| a trial may record (rad/s^2, default 1e4).
    torque_factor : float
        Largest |tau| a trial may record, as a multiple of the joint's effort limit (default
        2: the exoskeleton cannot produce more; a larger value is a unit or sensor error).
    """

    growth_factor: float = 2.0
    growth_floor: float = 1e-3
    position_margin: float = 0.05
    max_gap_samples: float = 5.0
    rate_tolerance: float = 0.01
    max_file_bytes: int = MAX_TABLE_BYTES
    max_speed: float = 50.0
    max_acceleration: float = 1e4
    torque_factor: float = 2.0

    def __post_init__(self):
        for name, v in vars(self).items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ExoIlcInputError(f"{name} must be a number, got {v!r}")
        if not (math.isfinite(self.growth_factor) and self.growth_factor >= 1):
            raise ExoIlcInputError(f"growth_factor must be >= 1, got {self.growth_factor!r}")
        for name in ("growth_floor", "position_margin", "rate_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ExoIlcInputError(f"{name} must be >= 0, got {v!r}")
        if not self.max_gap_samples >= 1:
            raise ExoIlcInputError(f"max_gap_samples must be >= 1, got {self.max_gap_samples!r}")
        if not int(self.max_file_bytes) > 0:
            raise ExoIlcInputError("max_file_bytes must be positive")
        for name in ("max_speed", "max_acceleration", "torque_factor"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ExoIlcInputError(f"{name} must be a finite number > 0, got {v!r}")


def check_reference_limits(path, ref: Reference, model) -> None:
    """Refuse a reference that leaves the arm's joint limits (one line naming sample and joint).

    Parameters
    ----------
    path : path-like
        The reference file, for messages.
    ref : Reference
    model : ArmModel
        The session's arm.
    """
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    if ref.n != model.nq:
        raise ExoIlcInputError(
            f"{path}: {ref.n} joint columns, the arm has {model.nq} joints "
            f"({', '.join(model.joint_names)})"
        )
    for j in range(ref.n):
        bad = np.flatnonzero((ref.q[:, j] < lo[j]) | (ref.q[:, j] > hi[j]))
        if bad.size:
            i = int(bad[0])
            raise ExoIlcInputError(
                f"{path}: sample {i} (t = {ref.t[i]:.6g} s), q{j + 1} = {ref.q[i, j]:.6g} rad "
                f"is outside the joint's limits [{lo[j]:.4g}, {hi[j]:.4g}] rad"
            )


def check_positions(table, model, limits: SessionLimits, ref: Reference) -> None:
    """Refuse a trial whose positions leave the joints' limits (plus the margin) within [0, T].

    Parameters
    ----------
    table : Table
        The trial.
    model : ArmModel
        The session's arm.
    limits : SessionLimits
    ref : Reference
    """
    lo0, hi0 = model.model.lowerPositionLimit, model.model.upperPositionLimit
    lo, hi = lo0 - limits.position_margin, hi0 + limits.position_margin
    t = table.column("t")
    inside = (t >= -0.5 * ref.dt) & (t <= ref.duration + 0.5 * ref.dt)
    for j in range(model.nq):
        q = table.column(f"q{j + 1}")
        bad = np.flatnonzero(inside & ((q < lo[j]) | (q > hi[j])))
        if bad.size:
            i = int(bad[0])
            raise ExoIlcInputError(
                f"{table.source}: line {table.line_of(i)} (t = {t[i]:.6g} s), column "
                f"{table.label(f'q{j + 1}')}: "
                f"{q[i]:.6g} rad is outside the joint's limits [{lo0[j]:.4g}, {hi0[j]:.4g}] rad "
                f"+ {limits.position_margin:g} rad"
            )


_SIGNALS = ("q", "qd", "qdd", "tau", "u")


def check_trial_values(table, limits: SessionLimits, effort_limit) -> None:
    """Refuse measured signals no arm and no exoskeleton can produce.

    |qd| over ``max_speed``, |qdd| or |u| over ``max_acceleration``, |tau| over
    ``torque_factor`` times the joint's effort limit, and a torque column that is exactly 0 at
    every sample (a sensor not connected: its zeros would teach the model a weightless arm)
    are each one line naming the column, the line and the sample.

    Parameters
    ----------
    table : Table
        The trial.
    limits : SessionLimits
    effort_limit : (n,) array
        The session's effort limits (N m), one per joint.
    """
    effort = np.asarray(effort_limit, float)
    n = effort.size
    bounds = {
        "qd": (np.full(n, limits.max_speed), "rad/s", "max_speed"),
        "qdd": (np.full(n, limits.max_acceleration), "rad/s^2", "max_acceleration"),
        "u": (np.full(n, limits.max_acceleration), "rad/s^2", "max_acceleration"),
        "tau": (limits.torque_factor * effort, "N m", f"{limits.torque_factor:g} x effort limit"),
    }
    for prefix, (bound, unit, why) in bounds.items():
        for j in range(n):
            if not table.has(f"{prefix}{j + 1}"):
                continue
            name = table.label(f"{prefix}{j + 1}")
            x = table.column(name)
            over = np.flatnonzero(np.abs(x) > bound[j])
            if over.size:
                i = int(over[0])
                raise ExoIlcInputError(
                    f"{table.source}: line {table.line_of(i)} (sample {i}), column {name}: "
                    f"{x[i]:.6g} {unit} is beyond {bound[j]:.6g} {unit} ({why}): not a value "
                    "this arm can have (other units?)"
                )
            if prefix == "tau" and not np.any(x):
                raise ExoIlcInputError(
                    f"{table.source}: column {name} is exactly 0 at every sample (a torque "
                    "sensor not connected?); leave the tau columns out to let the session "
                    "compute the torque"
                )


def on_grid(table, ref: Reference, limits: SessionLimits):
    """Signals of a trial table on the reference grid, and how they got there.

    Parameters
    ----------
    table : Table
        The trial.
    ref : Reference
    limits : SessionLimits

    Returns
    -------
    signals : dict of str to (N, n) array
        ``q`` and whichever of ``qd, qdd, tau, u`` the trial has.
    how : str
        On the grid, interpolated or resampled.

    Raises
    ------
    ExoIlcInputError
        The trial does not cover the reference, or has a gap over ``max_gap_samples``.
    """
    t = table.column("t")
    dt, T = ref.dt, ref.duration
    tol = 0.01 * dt
    if t[0] > tol or t[-1] < T - tol:
        raise ExoIlcInputError(
            f"{table.source}: covers t = {t[0]:.6g} .. {t[-1]:.6g} s, the reference "
            f"0 .. {T:.6g} s (a trial must cover the reference's duration)"
        )
    # the samples that matter: those in [0, T] and one on either side
    lo = max(int(np.searchsorted(t, 0.0, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, T, side="left")) + 1, t.size)
    tw = t[lo:hi]
    steps = np.diff(tw)
    if steps.size:
        g = int(np.argmax(steps))
        if steps[g] > limits.max_gap_samples * dt * (1 + 1e-9):
            raise ExoIlcInputError(
                f"{table.source}: line {table.line_of(lo + g + 1)}: a gap of {steps[g]:.6g} s "
                f"after t = {tw[g]:.6g} s, longer than {limits.max_gap_samples:g} samples "
                f"({limits.max_gap_samples * dt:.6g} s)"
            )
    groups = {
        s: [table.index(f"{s}{j}") for j in range(1, ref.n + 1)]
        for s in _SIGNALS
        if table.has(f"{s}1")
    }
    median = float(np.median(steps)) if steps.size else dt
    same_rate = abs(median - dt) <= limits.rate_tolerance * dt
    out = {}
    if same_rate and tw.size == ref.t.size and np.all(np.abs(tw - ref.t) <= 1e-9 * dt):
        for s, cols in groups.items():
            out[s] = table.data[lo:hi][:, cols].copy()
        return out, "on the reference grid"
    if same_rate:
        for s, cols in groups.items():
            block = table.data[lo:hi][:, cols]
            out[s] = np.column_stack([np.interp(ref.t, tw, block[:, j]) for j in range(ref.n)])
        return out, f"interpolated linearly onto the reference grid (median step {median:.6g} s)"
    from scipy.interpolate import make_interp_spline

    if tw.size < 4:
        raise ExoIlcInputError(f"{table.source}: too few samples ({tw.size}) to resample")
    for s, cols in groups.items():
        spline = make_interp_spline(tw, table.data[lo:hi][:, cols], k=3)
        out[s] = spline(np.clip(ref.t, tw[0], tw[-1]))
    return out, f"resampled from {1 / median:.6g} Hz by cubic spline"


def computed_torque(model, q, qd, u) -> np.ndarray:
    """The computed torque of eq. (9) along samples: ``A^(q) u + n^(q, qd)``, one RNEA each.

    Parameters
    ----------
    model : ArmModel
        The session's arm.
    q, qd, u : (N, n) arrays
        Positions (rad), velocities (rad/s) and the outer-loop input (rad/s^2).

    Returns
    -------
    (N, n) array
        N m.
    """
    from exo_ilc.dynamics.rigid_body import inverse_dynamics_along  # Pinocchio: on first use

    return inverse_dynamics_along(model, q, qd, np.asarray(u, float))


def torque_violation(tau: np.ndarray, effort_limit) -> str | None:
    """Why a feedforward's torque is unsafe (over the effort limits, not finite), or None.

    Parameters
    ----------
    tau : (N, n) array
        N m.
    effort_limit : (n,) array
        N m.
    """
    effort = np.asarray(effort_limit, float)
    if not np.all(np.isfinite(tau)):
        return "tau_ff is not finite"
    peak = np.abs(tau).max(axis=0)
    over = np.flatnonzero(peak > effort)
    if not over.size:
        return None
    j = int(over[0])
    return f"tau_ff{j + 1} peaks at {peak[j]:.3g} N m, over the effort limit {effort[j]:.3g} N m"


def growth_verdict(records: list, worst: float, limits: SessionLimits) -> str | None:
    """Why a trial with this worst max |e| does not advance the session (growth), or None.

    Parameters
    ----------
    records : list of dict
        The session's records so far.
    worst : float
        The new trial's worst-joint max |e| (rad).
    limits : SessionLimits
    """
    if not records:
        return None
    best = min(records, key=lambda r: max(r["max_abs_error"]))
    best_worst = max(best["max_abs_error"])
    if worst > limits.growth_factor * best_worst and worst > limits.growth_floor:
        return (
            f"error grew to {worst:.3g} rad, over {limits.growth_factor:g} x the best "
            f"trial {best['trial']} ({best_worst:.3g} rad)"
        )
    return None


def trial_data(table, ref: Reference, u_ff, feedback, model, limits, how=None) -> TrialData:
    """A trial table on the reference grid as the law sees it.

    Missing derivatives come from zero-phase Savitzky-Golay filtering of q, a missing ``u``
    is ``u_ff`` plus the PD feedback of eq. (20), a missing ``tau`` the computed torque the
    controller commanded (eq. 9; exact where nothing clipped).

    Parameters
    ----------
    table : Table
        The trial.
    ref : Reference
        The session's reference.
    u_ff : (N, n) array
        The feedforward the trial ran (rad/s^2).
    feedback : PDFeedback
        The exoskeleton's PD gains.
    model : ArmModel
        The session's arm.
    limits : SessionLimits
    how : list, optional
        Receives how the signals were put on the grid and what was rebuilt.

    Returns
    -------
    TrialData
    """
    sig, method = on_grid(table, ref, limits)
    if how is not None:
        how.append(method)
    q = sig["q"]
    qd, qdd = sig.get("qd"), sig.get("qdd")
    if qd is None or qdd is None:
        from exo_ilc.dynamics.identification import zero_phase_derivatives  # heavy: on use

        _, qd_f, qdd_f = zero_phase_derivatives(ref.t, q)
        qd = qd_f if qd is None else qd
        qdd = qdd_f if qdd is None else qdd
    u = sig.get("u")
    if u is None:
        u = u_ff + feedback(ref.q - q, ref.qd - qd)
    data = TrialData(ref.t, q, qd, qdd, u, u_ff, ref.q, ref.qd, ref.qdd, tau=sig.get("tau"))
    if data.tau is None:
        data = replace(data, tau=computed_torque(model, data.q, data.qd, data.u))
        if how is not None:
            how.append("tau rebuilt as the commanded computed torque (eq. 9)")
    return data


def trial_summary(table, data: TrialData, how: list) -> dict:
    """The measured part of a trial's record: samples, columns, grid, errors, peak torques.

    Parameters
    ----------
    table : Table
        The trial as read.
    data : TrialData
        On the grid (:func:`trial_data`).
    how : list of str
        What :func:`trial_data` reported.

    Returns
    -------
    dict
    """
    e = data.e
    rebuilt = any(h.startswith("tau rebuilt") for h in how)
    return {
        "samples": int(table.data.shape[0]),
        "columns": list(table.columns),
        "grid": how[0],
        "max_abs_error": np.abs(e).max(axis=0).tolist(),
        "rms_error": np.sqrt(np.mean(e**2, axis=0)).tolist(),
        "peak_torque": np.abs(data.tau).max(axis=0).tolist(),
        "torque_source": "computed" if rebuilt else "measured",
    }
