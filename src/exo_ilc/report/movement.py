"""Clinical movement measures of one trial: range of motion, peak speed and smoothness.

Pure numpy, on a trial's joint positions sampled uniformly in time:

- **range of motion** per joint: ``max q_j - min q_j`` (rad);
- **peak speed**: the largest joint-space speed ``||qd(t)||`` (rad/s), and per joint
  ``max |qd_j|``;
- **SPARC**, the spectral arc length of the speed profile (Balasubramanian, Melendez-Calderon,
  Roby-Brami and Burdet 2015), with the published parameters (zero padding to 2^(ceil(log2 N)
  + 4) samples, cut-off 10 Hz, amplitude threshold 0.05);
- **LDLJ**, the log dimensionless jerk (Hogan and Sternad 2009), in its speed form
  ``-ln(D^3 / v_peak^2 * integral ||d2v/dt2||^2 dt)`` (Balasubramanian et al. 2015) and
  in its amplitude form ``-ln(D^5 / A^2 * integral ||d3q/dt3||^2 dt)`` (Hogan and Sternad
  2009, with A the joint-space distance from the first to the last position); in both the
  jerk is that of the joint velocity vector.

Both smoothness measures are negative; closer to zero is smoother. A minimum-jerk reach has
LDLJ -ln(720 / 1.875^2) = -5.322 in the speed form and -ln(720) = -6.579 in the amplitude
form (analytic), and SPARC -1.402 (computed with the paper's parameters, the same for any
duration of 0.5 s or more and any amplitude). Definitions and references:
``docs/movement-measures.md``.

Derivatives come from a Savitzky-Golay fit (a polynomial of degree 5 over ``window``
seconds, least squares, written here in numpy): it reproduces a quintic exactly and keeps
encoder noise from dominating the jerk. ``window=0`` differentiates the samples as given
(``numpy.gradient``, second order).
"""

from __future__ import annotations

import math

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "derivatives",
    "range_of_motion",
    "sparc",
    "ldlj",
    "trial_measures",
    "DEFAULT_WINDOW",
]

#: Savitzky-Golay window (s) of :func:`trial_measures`: the session's own (50 ms).
DEFAULT_WINDOW = 0.05
_ORDER = 5  # polynomial degree of the fit: a quintic (minimum jerk) is reproduced exactly


def _check(t, q) -> tuple[np.ndarray, np.ndarray, float]:
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size:
        raise ExoIlcInputError(f"t ({t.shape}) and q ({q.shape}) need one row per sample")
    if t.size < 8:
        raise ExoIlcInputError(f"a trial needs at least 8 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ExoIlcInputError("t and q must be finite")
    steps = np.diff(t)
    dt = float(steps.mean())
    if not (dt > 0 and np.allclose(steps, dt, rtol=1e-6, atol=0.0)):
        raise ExoIlcInputError("t must be uniformly sampled and ascending")
    return t, q, dt


def _sg_derivatives(q: np.ndarray, dt: float, half: int) -> list[np.ndarray]:
    """Least-squares polynomial fits over 2*half+1 samples: q and its first 3 derivatives."""
    n, w = q.shape[0], 2 * half + 1
    x = (np.arange(w) - half) * dt
    pinv = np.linalg.pinv(np.vander(x, _ORDER + 1, increasing=True))  # (order+1, w)
    out = [np.empty_like(q) for _ in range(4)]
    for d in range(4):  # interior: the fitted polynomial's d-th derivative at the centre
        kernel = math.factorial(d) * pinv[d]
        for j in range(q.shape[1]):
            out[d][half : n - half, j] = np.correlate(q[:, j], kernel, mode="valid")
    for start, rows in ((0, range(half)), (n - w, range(n - half, n))):
        coeff = pinv @ q[start : start + w]  # the edge window's polynomial, per joint
        for i in rows:
            xi = (i - start - half) * dt
            for d in range(4):
                powers = np.array(
                    [math.perm(k, d) * xi ** (k - d) if k >= d else 0.0 for k in range(_ORDER + 1)]
                )
                out[d][i] = powers @ coeff
    return out


def derivatives(t, q, window: float = DEFAULT_WINDOW) -> tuple[np.ndarray, ...]:
    """Position, velocity, acceleration and jerk of a uniformly sampled trial.

    Parameters
    ----------
    t : (N,) array
        Sample times (s), uniform.
    q : (N, n) or (N,) array
        Joint positions (rad).
    window : float
        Savitzky-Golay window (s): a degree-5 polynomial fitted over the samples within
        ``window / 2`` of each sample (at least 7 samples, at most N). 0: ``numpy.gradient``
        of the samples, applied three times.

    Returns
    -------
    q, qd, qdd, qddd : (N, n) arrays
        Smoothed positions and their derivatives (rad, rad/s, rad/s^2, rad/s^3).
    """
    t, q, dt = _check(t, q)
    if not (math.isfinite(window) and window >= 0):
        raise ExoIlcInputError(f"window must be a finite number of seconds >= 0, got {window!r}")
    if window == 0:
        qd = np.gradient(q, dt, axis=0, edge_order=2)
        qdd = np.gradient(qd, dt, axis=0, edge_order=2)
        return q, qd, qdd, np.gradient(qdd, dt, axis=0, edge_order=2)
    half = max(3, round(window / (2 * dt)))
    half = min(half, (q.shape[0] - 1) // 2)
    return tuple(_sg_derivatives(q, dt, half))


def range_of_motion(q) -> np.ndarray:
    """Range of motion per joint: ``max q_j - min q_j`` over the trial (rad).

    Parameters
    ----------
    q : (N, n) array
        Joint positions.

    Returns
    -------
    (n,) array
    """
    q = np.asarray(q, dtype=float)
    q = q[:, None] if q.ndim == 1 else q
    return q.max(axis=0) - q.min(axis=0)


def sparc(speed, dt: float, pad_level: int = 4, cutoff: float = 10.0, threshold: float = 0.05):
    """Spectral arc length of a speed profile (Balasubramanian et al. 2015).

    Parameters
    ----------
    speed : (N,) array
        Speed samples (any unit; the measure is dimensionless).
    dt : float
        Sampling step (s).
    pad_level : int
        Zero padding to ``2 ** (ceil(log2 N) + pad_level)`` samples (the paper's 4).
    cutoff : float
        Largest frequency considered (Hz; the paper's 10 Hz).
    threshold : float
        Amplitude threshold of the adaptive cut-off (the paper's 0.05): the arc runs from
        the first to the last frequency below ``cutoff`` whose normalised magnitude reaches
        it.

    Returns
    -------
    float
        ``-sum sqrt((df / (f_c - f_0))^2 + dM^2)`` over the selected spectrum, M the Fourier
        magnitude normalised by its largest value; negative, 0 would be a constant speed.
    """
    v = np.asarray(speed, dtype=float)
    if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)):
        raise ExoIlcInputError("sparc: speed must be a finite 1-D array of 2 samples or more")
    if not np.any(v):
        raise ExoIlcInputError("sparc: the speed is zero throughout (no movement)")
    nfft = int(2 ** (math.ceil(math.log2(v.size)) + pad_level))
    f = np.fft.rfftfreq(nfft, dt)
    mag = np.abs(np.fft.rfft(v, nfft))
    mag = mag / mag.max()
    keep = f <= cutoff
    f, mag = f[keep], mag[keep]
    above = np.nonzero(mag >= threshold)[0]
    f, mag = f[above[0] : above[-1] + 1], mag[above[0] : above[-1] + 1]
    if f.size < 2:
        return 0.0
    span = f[-1] - f[0]
    return -float(np.sum(np.sqrt((np.diff(f) / span) ** 2 + np.diff(mag) ** 2)))


def ldlj(t, qd, qddd, form: str = "speed") -> float:
    """Log dimensionless jerk of a joint-space movement (Hogan and Sternad 2009).

    Parameters
    ----------
    t : (N,) array
        Sample times (s), uniform; the movement's duration is ``D = t[-1] - t[0]``.
    qd, qddd : (N, n) arrays
        Velocity and jerk (the velocity's second derivative).
    form : {"speed", "amplitude"}
        ``"speed"``: ``-ln(D^3 / v_peak^2 * integral ||qddd||^2 dt)``, ``v_peak = max
        ||qd||`` (Balasubramanian et al. 2015, eq. 7, with the jerk of the velocity
        vector); ``"amplitude"``: ``-ln(D^5 / A^2 * integral ||qddd||^2 dt)``, ``A =
        ||integral qd dt||`` the distance from the first to the last position (Hogan and
        Sternad 2009).

    Returns
    -------
    float
        Negative; closer to zero is smoother.
    """
    t = np.asarray(t, dtype=float)
    duration = float(t[-1] - t[0])
    dt = duration / (t.size - 1)
    qd = np.asarray(qd, float).reshape(t.size, -1)
    qddd = np.asarray(qddd, float).reshape(t.size, -1)
    integral = float(np.trapezoid(np.einsum("ij,ij->i", qddd, qddd), dx=dt))
    if form == "speed":
        scale = float(np.linalg.norm(qd, axis=1).max())
        power = 3
    elif form == "amplitude":
        scale = float(np.linalg.norm(np.trapezoid(qd, dx=dt, axis=0)))
        power = 5
    else:
        raise ExoIlcInputError(f"ldlj: form must be 'speed' or 'amplitude', got {form!r}")
    if scale == 0:
        raise ExoIlcInputError(f"ldlj: the movement's {form} is zero")
    value = duration**power / scale**2 * integral
    return -math.log(value) if value > 0 else math.inf


def trial_measures(t, q, window: float = DEFAULT_WINDOW) -> dict:
    """The clinical measures of one trial, as JSON-ready numbers.

    Parameters
    ----------
    t : (N,) array
        Sample times (s), uniform.
    q : (N, n) array
        Joint positions (rad), as recorded (derivatives are taken here).
    window : float
        Savitzky-Golay window (s) of the derivatives (:func:`derivatives`).

    Returns
    -------
    dict
        ``range_of_motion`` (n rad), ``peak_joint_speed`` (n rad/s, ``max |qd_j|``),
        ``peak_speed`` (rad/s, ``max ||qd||``), ``sparc``, ``ldlj`` (speed form) and
        ``ldlj_amplitude``; ``sparc`` and the two ``ldlj`` are None for a trial without
        movement (or, ``ldlj_amplitude``, one ending where it started).

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 1001)
    >>> tau = t / t[-1]
    >>> q = np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, [1.0, 0.5])
    >>> m = trial_measures(t, q)
    >>> round(m["ldlj"], 3), round(m["ldlj_amplitude"], 3), round(m["sparc"], 2)
    (-5.322, -6.579, -1.4)
    """
    t, q, _ = _check(t, q)
    _, qd, _, qddd = derivatives(t, q, window)
    speed = np.linalg.norm(qd, axis=1)
    moving = bool(np.any(speed > 0))

    def guarded(func, *args, **kwargs):
        try:
            value = func(*args, **kwargs)
        except ExoIlcInputError:
            return None
        return value if math.isfinite(value) else None

    dt = float(t[1] - t[0])
    return {
        "range_of_motion": range_of_motion(q).tolist(),
        "peak_joint_speed": np.abs(qd).max(axis=0).tolist(),
        "peak_speed": float(speed.max()),
        "sparc": guarded(sparc, speed, dt) if moving else None,
        "ldlj": guarded(ldlj, t, qd, qddd) if moving else None,
        "ldlj_amplitude": guarded(ldlj, t, qd, qddd, form="amplitude") if moving else None,
    }
