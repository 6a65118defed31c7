"""Reference trajectories q_d(t) sampled on a uniform grid.

* :meth:`Reference.quintic` -- the paper's fifth-order polynomials (eq. 17): rest-to-rest,
  zero end velocities and accelerations.
* :meth:`Reference.from_arrays` -- any sampled motion; missing derivatives come from a
  quintic smoothing-free interpolating spline (scipy).
* :meth:`Reference.from_callable` -- a function of time returning q, or (q, qd, qdd).
* :meth:`Reference.from_file` -- a CSV (with a header ``t`` and ``q1..qN`` or ``q_<joint>``,
  or ``t, q1..qN`` without one) or an OpenSim ``.mot``/``.sto`` file, read by
  :func:`exo_ilc.io.read_reference_file`, the one reader every command and scenario uses.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.tables import MAX_SAMPLES, MAX_TABLE_BYTES, check_sample_count, read_reference_file

__all__ = ["Reference", "time_grid", "quintic_coefficients", "MAX_SAMPLES"]


def time_grid(duration: float, dt: float) -> np.ndarray:
    """Uniform grid 0, dt, ..., T; ``T / dt`` must be an integer (within 1e-9).

    At most :data:`~exo_ilc.io.MAX_SAMPLES` samples, checked before the grid is allocated.

    Parameters
    ----------
    duration : float
        T (s).
    dt : float
        Sample period (s).
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ExoIlcInputError(f"duration T must be positive, got {duration!r}")
    if not (math.isfinite(dt) and 0 < dt <= duration / 2):
        raise ExoIlcInputError(f"sample time dt must be in (0, T/2], got {dt!r}")
    steps = duration / dt
    check_sample_count(f"T = {duration:g} s at dt = {dt:g} s", steps + 1)
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise ExoIlcInputError(f"T = {duration} is not a whole number of samples dt = {dt}")
    return np.linspace(0.0, duration, int(round(steps)) + 1)


def quintic_coefficients(q0: float, qT: float, duration: float) -> np.ndarray:
    """a0..a5 of the rest-to-rest quintic from q0 to qT over [0, T] (eq. 17).

    Parameters
    ----------
    q0, qT : float
        Start and end positions (rad).
    duration : float
        Motion time T (s).
    """
    d = qT - q0
    T = duration
    return np.array([q0, 0.0, 0.0, 10 * d / T**3, -15 * d / T**4, 6 * d / T**5])


def _check_grid(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 6:
        raise ExoIlcInputError("reference time grid must be 1-D with at least 6 samples")
    check_sample_count("reference time grid", t.size)
    steps = np.diff(t)
    if not np.allclose(steps, steps[0], rtol=1e-9, atol=0) or steps[0] <= 0:
        raise ExoIlcInputError("reference time grid must be uniform and ascending")
    if abs(t[0]) > 1e-12:
        raise ExoIlcInputError(f"reference time grid must start at 0, starts at {t[0]}")
    return t


@dataclass(frozen=True)
class Reference:
    """A sampled reference q_d with its first two derivatives.

    Attributes
    ----------
    t : (N,) array
        Uniform grid from 0 to T.
    q, qd, qdd : (N, n) arrays
    name : str
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    name: str = "custom"

    def __post_init__(self):
        t = _check_grid(self.t)
        object.__setattr__(self, "t", t)
        for name in ("q", "qd", "qdd"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[0] != t.size:
                raise ExoIlcInputError(
                    f"reference {name} must have shape ({t.size}, n), got {np.shape(a)}"
                )
            if not np.all(np.isfinite(a)):
                raise ExoIlcInputError(f"reference {name} contains NaN or Inf")
            object.__setattr__(self, name, a)
        if not (self.q.shape == self.qd.shape == self.qdd.shape):
            raise ExoIlcInputError("reference q, qd, qdd must have the same shape")

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        """T (s)."""
        return float(self.t[-1])

    @classmethod
    def quintic(cls, q_final, duration: float = 5.0, dt: float = 1e-3, q_initial=None):
        """The paper's reference (eq. 17): quintic rest-to-rest motions.

        Parameters
        ----------
        q_final : (n,) array_like
            q_d(T), default in the paper (pi/2, pi/4, pi/6).
        duration : float
            T (s), default 5.
        dt : float
            Sample time (s), default 1 ms.
        q_initial : (n,) array_like, optional
            q_d(0), default zeros.

        Returns
        -------
        Reference

        Examples
        --------
        >>> ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6])
        >>> ref.q.shape, round(float(ref.q[-1, 0]), 6)
        ((5001, 3), 1.570796)
        """
        t = time_grid(duration, dt)
        qT = np.atleast_1d(np.asarray(q_final, dtype=float))
        q0 = np.zeros_like(qT) if q_initial is None else np.asarray(q_initial, float)
        if q0.shape != qT.shape or qT.ndim != 1:
            raise ExoIlcInputError("q_initial and q_final must be 1-D of the same length")
        coeffs = np.stack(
            [quintic_coefficients(a, b, duration) for a, b in zip(q0, qT, strict=True)], 1
        )
        powers = t[:, None] ** np.arange(6)[None, :]
        q = powers @ coeffs
        d1 = np.arange(1, 6) * (t[:, None] ** np.arange(0, 5))
        d2 = np.arange(2, 6) * np.arange(1, 5) * (t[:, None] ** np.arange(0, 4))
        return cls(t, q, d1 @ coeffs[1:], d2 @ coeffs[2:], name="quintic")

    @classmethod
    def from_arrays(cls, t, q, qd=None, qdd=None, name: str = "sampled"):
        """A reference from sampled arrays; missing derivatives from a quintic spline.

        Parameters
        ----------
        t : (N,) array_like
            Uniform grid starting at 0.
        q : (N, n) array_like
        qd, qdd : (N, n) array_like, optional
        """
        t = _check_grid(t)
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[:, None]
        if t.ndim != 1 or q.shape[0] != t.size:
            raise ExoIlcInputError(f"reference q must have shape ({t.size}, n), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ExoIlcInputError("reference q contains NaN or Inf")
        if qd is None or qdd is None:
            from scipy.interpolate import make_interp_spline  # slow to import: on first use

            spline = make_interp_spline(t, q, k=5)
            qd = spline.derivative(1)(t) if qd is None else qd
            qdd = spline.derivative(2)(t) if qdd is None else qdd
        return cls(t, q, qd, qdd, name=name)

    @classmethod
    def from_callable(cls, func: Callable, duration: float = 5.0, dt: float = 1e-3, name="f"):
        """A reference from ``func(t)`` evaluated on the grid (t is the (N,) array).

        ``func`` returns q of shape (N, n), or a tuple (q, qd, qdd).

        Parameters
        ----------
        func : callable
            ``func(t)`` for the (N,) time array.
        duration : float
            Length of the motion (s).
        dt : float
            Sample period (s).
        name : str
            Name of the reference.
        """
        t = time_grid(duration, dt)
        out = func(t)
        if isinstance(out, tuple):
            if len(out) != 3:
                raise ExoIlcInputError("a reference function returns q or (q, qd, qdd)")
            return cls(t, *out, name=name)
        return cls.from_arrays(t, out, name=name)

    @classmethod
    def from_file(
        cls,
        path,
        columns=None,
        dt: float | None = None,
        dt_option: str = "--dt",
        max_bytes: int = MAX_TABLE_BYTES,
        joints=None,
    ) -> Reference:
        """A reference read from a file: shifted to start at 0, uniform, resampled on request.

        Parameters
        ----------
        path : path-like
            ``.csv`` (a header ``t`` and ``q1..qN`` or ``q_<joint>``, or ``t, q1..qN`` without
            a header; a UTF-8 byte order mark, trailing blank and ``#`` lines accepted) or
            OpenSim ``.mot``/``.sto``.
        columns : sequence of str, optional
            OpenSim columns for q1..qN (``-name`` flips a sign).
        dt : float, optional
            Sample time of the result (s): the file's grid is resampled by cubic spline
            unless its step already equals ``dt``. The new grid's size is checked before it
            is allocated (at most :data:`MAX_SAMPLES`).
        dt_option : str
            What to name when ``dt`` does not fit the motion (``--dt``, ``run.dt``).
        max_bytes : int
            Largest file read.
        joints : None, int or sequence of str
            The arm's joints, their names or their number (:func:`exo_ilc.io.joint_spec`);
            default the paper's three.

        Returns
        -------
        Reference
            Named after the file's stem, one column per joint.

        Raises
        ------
        ExoIlcInputError
            One line naming the file (and line, sample, column) or ``dt_option``.
        """
        path = Path(path)
        t, q = read_reference_file(path, columns, max_bytes, joints)
        t = np.asarray(t, float) - float(t[0])
        if t.size < 6:
            raise ExoIlcInputError(f"{path}: a reference needs at least 6 samples, has {t.size}")
        steps = np.diff(t)
        mean = t[-1] / (t.size - 1)
        worst = int(np.argmax(np.abs(steps - mean)))
        if abs(steps[worst] - mean) > 1e-6 * mean:
            raise ExoIlcInputError(
                f"{path}: not uniformly sampled (step {worst + 1} is {steps[worst]:.9g} s, the "
                f"mean {mean:.9g} s); resample it onto a uniform grid"
            )
        ref = cls.from_arrays(np.arange(t.size) * mean, q, name=path.stem)
        if dt is not None and not math.isclose(ref.dt, float(dt), rel_tol=1e-9):
            try:
                ref = ref.resampled(float(dt))
            except ExoIlcInputError as exc:
                raise ExoIlcInputError(f"{dt_option}: {exc}") from None
        return ref

    def resampled(self, dt: float) -> Reference:
        """The same motion on another grid (spline interpolation of q, qd, qdd).

        Parameters
        ----------
        dt : float
            New sample period (s).
        """
        from scipy.interpolate import make_interp_spline  # slow to import: on first use

        t = time_grid(self.duration, dt)
        parts = [make_interp_spline(self.t, x, k=3)(t) for x in (self.q, self.qd, self.qdd)]
        return Reference(t, *parts, name=self.name)
