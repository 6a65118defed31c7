"""The ILC interface on sampled trial data (never imports Pinocchio or a simulator).

Structure (after IterativeLearningControl2.jl: one small type per algorithm behind one
interface):

* :class:`TrialData` -- what one trial leaves behind: time grid, q, qd, qdd, the input applied
  and its feedforward part, the reference, and optionally the joint torque and where the
  actuators saturated;
* :class:`PDFeedback` -- the closed-loop (current-trial) term ``Kp e_k + Kv ed_k`` of eq. (12);
* :class:`LearningLaw` -- the open-loop (learned) term: ``initial(...)`` gives trial 1's
  feedforward, ``update(trial)`` the next trial's; :class:`LearningUpdate` is its result.

The paper's law is in :mod:`exo_ilc.control.sgn_pdd2`, the baselines in
:mod:`exo_ilc.control.laws` and :mod:`exo_ilc.control.model_based`.

Sign convention: ``e = q_d - q`` (paper, after eq. 12).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields

import numpy as np

from exo_ilc import checks
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "TrialData",
    "PDFeedback",
    "LearningUpdate",
    "LearningLaw",
    "LawWrapper",
    "as_number",
    "as_integer",
    "as_gain",
]


def as_number(
    name: str,
    value,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    open_lo: bool = False,
    open_hi: bool = False,
) -> float:
    """A law parameter as a finite float within ``[lo, hi]``; one line naming it otherwise.

    The laws call it wherever they turn a parameter into a float; it is the project's one
    numeric check (:func:`exo_ilc.checks.check_number`), returning a float.

    Parameters
    ----------
    name : str
        The parameter (and where it comes from) as the error message names it.
    value : object
        The value given.
    lo, hi : float
        Allowed range (closed unless ``open_lo`` / ``open_hi``).
    open_lo, open_hi : bool
        Whether ``lo`` / ``hi`` themselves are excluded.

    Returns
    -------
    float

    Raises
    ------
    ExoIlcInputError
        When the value is not a number, not finite, too large for a float or out of range.

    Examples
    --------
    >>> as_number("r", 1e-5, 0.0, open_lo=True)
    1e-05
    """
    checked = checks.check_number(value, name, lo, hi, open_lo=open_lo, open_hi=open_hi)
    return float(checked)


def as_integer(name: str, value, lo: int, hi: int) -> int:
    """A count parameter (iterations, an order) as an int in ``[lo, hi]``; one line otherwise.

    Parameters
    ----------
    name : str
        The parameter (and where it comes from) as the error message names it.
    value : object
        The value given: an integer (not a bool, not a float).
    lo, hi : int
        Allowed range (closed).

    Returns
    -------
    int

    Raises
    ------
    ExoIlcInputError
    """
    return int(checks.check_number(value, name, lo, hi, integer=True))


def as_gain(
    name: str,
    value,
    n: int,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    open_lo: bool = False,
) -> np.ndarray:
    """A per-joint gain as an (n,) float array: one number for every joint, or n numbers.

    Each entry is checked by :func:`as_number`; a sequence of another length is refused
    with one line naming the parameter and the expected shape (no NumPy broadcast error).

    Parameters
    ----------
    name : str
        The parameter (and where it comes from) as the error message names it.
    value : float or (n,) array_like
        One value for every joint, or one per joint.
    n : int
        Number of joints.
    lo, hi : float
        Allowed range of each entry (closed unless ``open_lo``).
    open_lo : bool
        Whether ``lo`` itself is excluded.

    Returns
    -------
    (n,) array
        A new array.

    Raises
    ------
    ExoIlcInputError

    Examples
    --------
    >>> as_gain("gp", 2.0, 3).tolist()
    [2.0, 2.0, 2.0]
    """
    if isinstance(value, np.ndarray | list | tuple):
        try:
            array = np.asarray(value, dtype=object)
        except ValueError:  # ragged: one entry per item, each refused below unless a number
            array = np.empty(len(value), dtype=object)
            array[:] = list(value)
        shape = array.shape
        entries = [x.item() if isinstance(x, np.generic) else x for x in array.ravel()]
    else:
        entries, shape = [value], ()
    if len(shape) > 1 or (len(shape) == 1 and len(entries) not in (1, n)):
        got = f"shape {shape}" if len(shape) > 1 else f"{len(entries)} values"
        raise ExoIlcInputError(
            f"{name}: expected one number or {n} numbers (one per joint), got {got}"
        )
    label = [name] if len(entries) == 1 else [f"{name}[{j}]" for j in range(n)]
    out = [as_number(w, v, lo, hi, open_lo=open_lo) for w, v in zip(label, entries, strict=True)]
    return np.array(out * n if len(out) == 1 else out, dtype=float)


def _check_2d(name: str, a, shape, t: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ExoIlcInputError(f"trial data {name!r} must have shape {shape}, got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise ExoIlcInputError(
            f"trial data {name!r} is not finite at sample {k} (t = {t[k]:.6g} s), joint "
            f"{j + 1}: {a[k, j]}"
        )
    return a


_OPTIONAL = ("tau", "saturated")


@dataclass(frozen=True)
class TrialData:
    """Sampled signals of one trial.

    Attributes
    ----------
    t : (N,) array
        Uniform time grid from 0 to T (s).
    q, qd, qdd : (N, n) arrays
        Joint positions, velocities and accelerations (rad, rad/s, rad/s^2). ``qdd[k]`` is
        the acceleration the plant had at ``t[k]``.
    u : (N, n) array
        The whole outer-loop input applied, ``u_ff + u_fb`` (rad/s^2), the paper's u_k.
    u_ff : (N, n) array
        Its feedforward (learned) part.
    q_ref, qd_ref, qdd_ref : (N, n) arrays
        The reference q_d and its derivatives.
    tau : (N, n) array or None
        Joint torque the actuators applied (N m), when the plant or the recording has it.
    saturated : (N, n) bool array or None
        Where that torque was clipped at an actuator limit, when known.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    u_ff: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    tau: np.ndarray | None = None
    saturated: np.ndarray | None = None

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim == 1 and not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0])
            raise ExoIlcInputError(f"trial time grid is not finite at sample {k}: {t[k]}")
        if t.ndim != 1 or t.size < 3 or not np.all(np.diff(t) > 0):
            raise ExoIlcInputError("trial time grid must be 1-D, ascending, with >= 3 samples")
        object.__setattr__(self, "t", t)
        shape = np.shape(self.q)
        if len(shape) != 2 or shape[0] != t.size:
            raise ExoIlcInputError(f"trial data 'q' must have shape ({t.size}, n), got {shape}")
        for f in fields(self)[1:]:
            value = getattr(self, f.name)
            if f.name in _OPTIONAL:
                if value is None:
                    continue
                if f.name == "saturated":
                    value = np.asarray(value, dtype=bool)
                    if value.shape != shape:
                        raise ExoIlcInputError(
                            f"trial data 'saturated' must have shape {shape}, got {value.shape}"
                        )
                    object.__setattr__(self, f.name, value)
                    continue
            object.__setattr__(self, f.name, _check_2d(f.name, value, shape, t))

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return float(self.t[1] - self.t[0])

    @property
    def uniform(self) -> bool:
        """Whether the time grid is uniform (to 1e-9 relative)."""
        steps = np.diff(self.t)
        return bool(np.ptp(steps) <= 1e-9 * steps[0])

    @property
    def e(self) -> np.ndarray:
        """Tracking error e = q_d - q."""
        return self.q_ref - self.q

    @property
    def ed(self) -> np.ndarray:
        """Velocity error."""
        return self.qd_ref - self.qd

    @property
    def edd(self) -> np.ndarray:
        """Acceleration error from the plant's acceleration."""
        return self.qdd_ref - self.qdd


@dataclass(frozen=True)
class PDFeedback:
    """Current-trial PD feedback of eq. (12): ``u_fb = Kp e + Kv ed`` (diagonal gains, eq. 20).

    Parameters
    ----------
    kp, kv : (n,) array_like
        Diagonals of Kp and Kv, >= 0.
    """

    kp: np.ndarray
    kv: np.ndarray

    def __post_init__(self):
        shapes = tuple(np.shape(np.asarray(g, dtype=object)) for g in (self.kp, self.kv))
        if len(shapes[0]) != 1 or shapes[0] != shapes[1]:
            raise ExoIlcInputError(f"Kp and Kv must be 1-D of one length: {shapes[0]}, {shapes[1]}")
        kp, kv = (as_gain(name, g, shapes[0][0]) for name, g in (("Kp", self.kp), ("Kv", self.kv)))
        if np.any(kp < 0) or np.any(kv < 0):
            raise ExoIlcInputError("Kp and Kv must be >= 0 (positive semi-definite diagonals)")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kv", kv)

    def __call__(self, e, ed) -> np.ndarray:
        """Feedback input for errors of shape (..., n).

        Parameters
        ----------
        e, ed : (..., n) array_like
            Position (rad) and velocity (rad/s) errors, joints last.

        Returns
        -------
        (..., n) array
            ``kp e + kv ed`` (rad/s^2).
        """
        return self.kp * e + self.kv * ed


@dataclass(frozen=True)
class LearningUpdate:
    """Result of a learning step.

    Attributes
    ----------
    u_ff : (N, n) array
        Feedforward for the next trial.
    info : dict of str to (n,) arrays
        Per-joint diagnostics (for the paper's law: ``se``, ``sed``, ``sedd``, ``M``,
        ``M1``, ``M2``).
    controller : object or None
        A new model for the plant's computed-torque loop (eq. 9) from the next trial on,
        opaque to the control layer (built and consumed by the sim layer, e.g. an identified
        arm for adaptive computed torque); None keeps the plant's.
    """

    u_ff: np.ndarray
    info: dict = field(default_factory=dict)
    controller: object | None = None


class LearningLaw(ABC):
    """Interface of an ILC learning law: feedforward for trial 1, then trial-to-trial updates.

    Subclasses implement :meth:`update`; :meth:`initial` defaults to zero feedforward.
    """

    #: Short name used in tables and file names.
    name: str = "law"
    #: Keys of :attr:`LearningUpdate.info` that a run records per iteration, one value per
    #: joint (the paper's law: its schedule values ``M``, ``M1``, ``M2``); none by default.
    diagnostics: tuple[str, ...] = ()

    def initial(self, t: np.ndarray, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """Feedforward of the first trial (default: zero, u_0 = 0).

        Parameters
        ----------
        t : (N,) array
            Sample times (s).
        q_ref, qd_ref, qdd_ref : (N, n) array_like
            Reference positions (rad), velocities (rad/s) and accelerations (rad/s^2).

        Returns
        -------
        (N, n) array
            Feedforward u_0 (rad/s^2).
        """
        return np.zeros_like(np.asarray(q_ref, dtype=float))

    @abstractmethod
    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward from the data of the trial just run.

        Parameters
        ----------
        trial : TrialData
            Measured (or simulated) data of the trial just run with feedforward ``trial.u_ff``.

        Returns
        -------
        LearningUpdate
            The next feedforward and per-joint diagnostics.
        """

    def describe(self) -> dict:
        """Configuration for run records."""
        return {"name": self.name}

    def predicted_error(self, u_ff: np.ndarray):
        """What the law's model of the patient expects the next trial to show at ``u_ff``.

        Parameters
        ----------
        u_ff : (N, n) array
            A feedforward the law might propose (rad/s^2), after an :meth:`update`.

        Returns
        -------
        tuple or None
            ``(e, spread)``: the expected error q_d - q (N, n) and how far (rad, max over
            samples and joints) a trial of this patient may depart from it without anything
            unusual happening; None when the law has no model (the default).
        """
        return None


class LawWrapper(LearningLaw):
    """A law around another: its name, joints, diagnostics and first feedforward are the inner's.

    Parameters
    ----------
    inner : LearningLaw
        The wrapped law.
    """

    def __init__(self, inner: LearningLaw):
        if not callable(getattr(inner, "update", None)):
            raise ExoIlcInputError(f"{type(self).__name__} wraps a law, got {inner!r}")
        self.inner = inner
        self.name = inner.name
        self.n = getattr(inner, "n", None)
        self.diagnostics = tuple(getattr(inner, "diagnostics", ()))

    def initial(self, t, q_ref, qd_ref, qdd_ref):
        """The wrapped law's first feedforward, unchanged.

        Overrides :meth:`LearningLaw.initial`.
        """
        return self.inner.initial(t, q_ref, qd_ref, qdd_ref)

    def predicted_error(self, u_ff):
        """The wrapped law's expectation (:meth:`LearningLaw.predicted_error`).

        Overrides :meth:`LearningLaw.predicted_error`.
        """
        return self.inner.predicted_error(u_ff)
