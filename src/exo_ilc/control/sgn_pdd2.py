"""The paper's open-loop sgnPDD^2 learning law (eq. 12, 13, 21) and its options.

:class:`SgnPDD2` implements the law on the :class:`~exo_ilc.control.base.LearningLaw`
interface; each of the paper's ambiguities is a named option of :class:`SgnPDD2Options`;
:func:`error_sums` computes the error sums of eq. (13).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np

from exo_ilc.control.base import LearningLaw, LearningUpdate, TrialData, as_number
from exo_ilc.control.schedules import AT_THRESHOLD, HOLE_FILL, StepSchedule
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "SgnPDD2Options",
    "SgnPDD2",
    "PAPER_SCHEDULES",
    "error_sums",
    "sign_with_deadband",
]

#: The paper's schedules M, M', M'' (eq. 21, Fig. 5): the law's defaults. The paper leaves M'
#: empty on 0.2 < |.| < 0.5 (NaN; :attr:`SgnPDD2Options.hole` fills it).
PAPER_SCHEDULES = {
    "M": StepSchedule((0.1, 0.5), (0.001, 0.005, 0.09)),
    "M1": StepSchedule((0.1, 0.2, 0.5), (0.01, 0.05, float("nan"), 0.09)),
    "M2": StepSchedule((0.5, 1.0), (0.001, 0.005, 0.01)),
}


def _njit_on_first_call(func):
    """``numba.njit(cache=True)(func)``, made at its first call.

    Importing numba takes a tenth of a second or more, and most commands that import the laws
    (every one that builds the registry) never run this one.
    """
    compiled = None

    @functools.wraps(func)
    def call(*args):
        nonlocal compiled
        if compiled is None:
            from numba import njit

            compiled = njit(cache=True)(func)
        return compiled(*args)

    return call


def _trapezoid(x: np.ndarray, trial: TrialData) -> np.ndarray:
    """Trapezoidal integral over the trial along axis 0 (closed form on a uniform grid)."""
    if trial.uniform:
        return (x.sum(axis=0) - 0.5 * (x[0] + x[-1])) * trial.dt
    return np.trapezoid(x, trial.t, axis=0)


def error_sums(trial: TrialData, mode: str, acceleration: str = "plant"):
    """Error sums se, s ed, s edd of eq. (13), per joint.

    Parameters
    ----------
    trial : TrialData
    mode : {"sum", "integral"}
        "sum" adds the samples as eq. (13) prints (scales with 1/dt); "integral" is the
        trapezoidal time integral over [0, T] (independent of the sample time).
    acceleration : {"plant", "differentiate"}
        Source of edd: the plant's acceleration, or the numerical derivative of ed.

    Returns
    -------
    e, ed, edd : (N, n) arrays
    se, sed, sedd : (n,) arrays
    """
    e, ed = trial.e, trial.ed
    if acceleration == "plant":
        edd = trial.edd
    elif acceleration == "differentiate":
        edd = np.gradient(ed, trial.t, axis=0)
    else:
        raise ExoIlcInputError(f"acceleration must be 'plant' or 'differentiate': {acceleration!r}")
    if mode == "sum":
        sums = [x.sum(axis=0) for x in (e, ed, edd)]
    elif mode == "integral":
        sums = [_trapezoid(x, trial) for x in (e, ed, edd)]
    else:
        raise ExoIlcInputError(f"error_sum must be 'sum' or 'integral', got {mode!r}")
    return e, ed, edd, *sums


_CHOICES = {
    "base": ("total", "feedforward"),
    "error_sum": ("sum", "integral"),
    "schedule_argument": ("own_sum", "error_sum"),
    "hole": HOLE_FILL,
    "acceleration": ("plant", "differentiate"),
    "at_threshold": AT_THRESHOLD,
    "initial_input": ("zero", "reference"),
}


@dataclass(frozen=True)
class SgnPDD2Options:
    """The paper's six ambiguities, each a named option.

    The paper (eq. 12, 13, 21) leaves open what ``u_{k-1}`` is, how the error sums are
    taken, what the schedules of M' and M'' depend on, the gap of eq. (21) between 0.2 and
    0.5, where the acceleration error comes from, and which band a threshold value takes;
    the option study (docs/paper-experiment.md, "Why these defaults") shows which choices
    matter.

    Attributes
    ----------
    base : {"total", "feedforward"}
        Ambiguity 1, what ``u_{k-1}`` in eq. (12) is: the whole input applied in the last
        trial (feedforward + feedback; open-closed ILC) or only its feedforward.
    error_sum : {"sum", "integral"}
        Ambiguity 2, eq. (13) as a plain sum over samples or a time integral.
    schedule_argument : {"own_sum", "error_sum"}
        Ambiguity 3: M', M'' depend on their own sums |s ed|, |s edd| (the text) or all on
        |se| (as eq. 21 prints).
    hole : {"lower", "upper"}
        Ambiguity 4: how M' is filled on 0.2 < |.| < 0.5, from the band below (0.05) or
        above (0.09).
    acceleration : {"plant", "differentiate"}
        Ambiguity 5: edd from the plant's acceleration or by differentiating the error.
    at_threshold : {"upper", "lower"}
        Ambiguity 6a: an argument equal to a threshold takes the band above or below.
    initial_input : {"zero", "reference"}
        Ambiguity 6b: trial 1's feedforward is zero (u_0 = 0) or the reference acceleration
        (what computed torque would feed forward).
    sign_deadband : float
        Not in the paper: ``sgn(x)`` is taken as 0 for ``|x| <= sign_deadband``, so that the
        sign of a signal at rounding level (e.g. edd(0) = 0 up to 1e-19 at the start of a
        trial, assumption A3) does not decide a learning step. Default 1e-9 (in rad, rad/s,
        rad/s^2), far below any tracking tolerance.
    """

    base: str = "total"
    error_sum: str = "integral"
    schedule_argument: str = "own_sum"
    hole: str = "lower"
    acceleration: str = "plant"
    at_threshold: str = "upper"
    initial_input: str = "zero"
    sign_deadband: float = 1e-9

    def __post_init__(self):
        object.__setattr__(
            self, "sign_deadband", as_number("sign_deadband", self.sign_deadband, 0.0)
        )
        for name, allowed in _CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ExoIlcInputError(f"option {name!r} must be one of {allowed}, got {value!r}")

    @staticmethod
    def choices() -> dict[str, tuple[str, ...]]:
        """Allowed values of every option (first: the default)."""
        return dict(_CHOICES)


def sign_with_deadband(x: np.ndarray, tol: float) -> np.ndarray:
    """sgn(x), 0 where |x| <= tol (the sign the law's steps take).

    Parameters
    ----------
    x : array
        Signals (errors).
    tol : float
        Deadband half-width, >= 0 (:attr:`SgnPDD2Options.sign_deadband`).

    Returns
    -------
    array
        -1, 0 or +1 per entry (float).
    """
    return np.sign(x) * (np.abs(x) > tol)


@_njit_on_first_call
def _trapezoid_error_sums(q_ref, q, qd_ref, qd, qdd_ref, qdd, dt):
    """se, s ed, s edd of eq. (13) as trapezoidal integrals on a uniform grid, one pass."""
    N, n = q.shape
    se, sed, sedd = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        a = b = c = 0.0
        for k in range(N):
            w = 0.5 if k == 0 or k == N - 1 else 1.0
            a += w * (q_ref[k, j] - q[k, j])
            b += w * (qd_ref[k, j] - qd[k, j])
            c += w * (qdd_ref[k, j] - qdd[k, j])
        se[j], sed[j], sedd[j] = a * dt, b * dt, c * dt
    return se, sed, sedd


@_njit_on_first_call
def _sign_step(base, q_ref, q, qd_ref, qd, qdd_ref, qdd, m, m1, m2, tol, out):
    """``out = base + sgn(e) M + sgn(ed) M' + sgn(edd) M''`` with the dead band, one pass."""
    N, n = q.shape
    for k in range(N):
        for j in range(n):
            step = 0.0
            x = q_ref[k, j] - q[k, j]
            if x > tol:
                step += m[j]
            elif x < -tol:
                step -= m[j]
            x = qd_ref[k, j] - qd[k, j]
            if x > tol:
                step += m1[j]
            elif x < -tol:
                step -= m1[j]
            x = qdd_ref[k, j] - qdd[k, j]
            if x > tol:
                step += m2[j]
            elif x < -tol:
                step -= m2[j]
            out[k, j] = base[k, j] + step


def _per_joint(schedules, n: int, label: str) -> tuple[StepSchedule, ...]:
    if isinstance(schedules, StepSchedule):
        return (schedules,) * n
    schedules = tuple(schedules)
    if len(schedules) != n or not all(isinstance(s, StepSchedule) for s in schedules):
        raise ExoIlcInputError(f"{label}: need one StepSchedule or {n} of them")
    return schedules


class SgnPDD2(LearningLaw):
    """The paper's open-loop sgnPDD^2 law (eq. 12, 13, 21).

    ``u_ff,k+1(t) = u_k(t) + sgn(e_k(t)) M + sgn(ed_k(t)) M' + sgn(edd_k(t)) M''`` with
    ``M = M(|se_k|)``, ``M' = M'(|s ed_k|)``, ``M'' = M''(|s edd_k|)`` step functions of the
    error sums of eq. (13), per joint. The paper writes the trial index so that the sums and
    errors of trial k-1 build trial k's input; the feedback ``Kp e_k + Kv ed_k`` of the
    current trial is added by the plant (see :class:`PDFeedback`).

    Parameters
    ----------
    M, M1, M2 : StepSchedule or sequence of StepSchedule (one per joint)
        The schedules M, M', M'' of eq. (21). Holes are filled by ``options.hole`` and the
        boundary rule set by ``options.at_threshold``.
    n : int
        Number of joints.
    options : SgnPDD2Options

    Examples
    --------
    >>> M = StepSchedule((0.1, 0.5), (0.001, 0.005, 0.09))
    >>> law = SgnPDD2(M, M, M, n=3)
    >>> law.options.base
    'total'
    """

    name = "sgn_pdd2"
    #: The schedule values of each update, recorded per iteration (Fig. 6).
    diagnostics = ("M", "M1", "M2")

    def __init__(self, M, M1, M2, n: int = 3, options: SgnPDD2Options | None = None):
        self.options = options or SgnPDD2Options()
        self.n = n

        def prep(s, label):
            out = []
            for sched in _per_joint(s, n, label):
                sched = sched.with_boundary(self.options.at_threshold)
                out.append(sched.filled(self.options.hole) if sched.has_hole else sched)
            return tuple(out)

        self.M, self.M1, self.M2 = prep(M, "M"), prep(M1, "M'"), prep(M2, "M''")

    def initial(self, t, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Zero, or the reference acceleration (option ``initial_input``).

        Overrides :meth:`LearningLaw.initial`.
        """
        qdd_ref = np.asarray(qdd_ref, dtype=float)
        if self.options.initial_input == "reference":
            return qdd_ref.copy()
        return np.zeros_like(qdd_ref)

    def gains(self, se, sed, sedd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Schedule values (M, M', M'') per joint for the error sums of one trial.

        Parameters
        ----------
        se, sed, sedd : (n,) array_like
            The trial's error sums of e, ed and edd per joint (signs are ignored).

        Returns
        -------
        M, M1, M2 : (n,) arrays
            The schedule values M, M' and M''.
        """
        se, sed, sedd = (np.abs(np.asarray(x, dtype=float)) for x in (se, sed, sedd))
        if self.options.schedule_argument == "error_sum":
            sed = sedd = se
        m = np.array([s(x) for s, x in zip(self.M, se, strict=True)])
        m1 = np.array([s(x) for s, x in zip(self.M1, sed, strict=True)])
        m2 = np.array([s(x) for s, x in zip(self.M2, sedd, strict=True)])
        return m, m1, m2

    def update(self, trial: TrialData) -> LearningUpdate:
        """Eq. (12)'s open-loop part from one trial's data.

        Overrides :meth:`LearningLaw.update`.
        """
        if trial.n != self.n:
            raise ExoIlcInputError(f"law is for {self.n} joints, trial has {trial.n}")
        o = self.options
        base = trial.u if o.base == "total" else trial.u_ff
        tol = o.sign_deadband
        if o.error_sum == "integral" and o.acceleration == "plant" and trial.uniform:
            # The common case in one compiled pass for the sums and one for the step
            # (the NumPy expression below is the reference; a test checks they agree).
            args = (trial.q_ref, trial.q, trial.qd_ref, trial.qd, trial.qdd_ref, trial.qdd)
            se, sed, sedd = _trapezoid_error_sums(*args, trial.dt)
            m, m1, m2 = self.gains(se, sed, sedd)
            u_next = np.empty_like(base)
            _sign_step(base, *args, m, m1, m2, tol, u_next)
        else:
            e, ed, edd, se, sed, sedd = error_sums(trial, o.error_sum, o.acceleration)
            m, m1, m2 = self.gains(se, sed, sedd)
            sgn = sign_with_deadband
            u_next = base + sgn(e, tol) * m + sgn(ed, tol) * m1 + sgn(edd, tol) * m2
        info = {"se": se, "sed": sed, "sedd": sedd, "M": m, "M1": m1, "M2": m2}
        return LearningUpdate(u_next, info)

    def describe(self) -> dict:
        """Name, options and the switching gain schedules M, Gp, Gd, Gdd as tables.

        Overrides :meth:`LearningLaw.describe`.
        """

        def table(scheds):
            return [{"thresholds": list(s.thresholds), "values": list(s.values)} for s in scheds]

        return {
            "name": self.name,
            "options": {f.name: getattr(self.options, f.name) for f in fields(self.options)},
            "M": table(self.M),
            "M1": table(self.M1),
            "M2": table(self.M2),
        }
