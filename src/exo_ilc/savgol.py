"""Savitzky-Golay smoothing without importing ``scipy.signal``.

``scipy.signal`` takes about half a second to import (it loads ``scipy.stats`` and wraps
every function of the package for other array libraries), a large part of a ``session add``
that only needs its ``savgol_filter``. :func:`savgol_filter` is SciPy's (1.17) for
``deriv=0, mode="interp"``, operation for operation -- the coefficients by
``scipy.linalg.lstsq``, the convolution by ``scipy.ndimage.convolve1d``, the edges by the same
scaled polynomial fit and Horner evaluation -- so it returns the same numbers, bit for bit
(``tests/test_savgol.py`` compares the two).
"""

from __future__ import annotations

import numpy as np

__all__ = ["savgol_filter"]


def _coefficients(window: int, order: int) -> np.ndarray:
    """``scipy.signal.savgol_coeffs(window, order)`` (odd window, deriv 0, use "conv")."""
    import scipy.linalg

    pos = window // 2
    x = np.flip(np.arange(-pos, window - pos, dtype=np.float64))
    A = x ** np.arange(order + 1, dtype=np.float64).reshape(-1, 1)
    y = np.zeros(order + 1)
    y[0] = 1.0
    eps = np.finfo(np.float64).eps * max(A.shape)
    return scipy.linalg.lstsq(A, y, cond=eps)[0]


def _edge(x: np.ndarray, start: int, stop: int, order: int, at: np.ndarray) -> np.ndarray:
    """The degree-``order`` fit to ``x[start:stop]`` evaluated at ``at`` (window offsets)."""
    import scipy.linalg

    edge = x[start:stop].reshape(stop - start, -1)
    s = np.arange(0, stop - start, dtype=x.dtype)
    lhs = s[:, None] ** np.flip(np.arange(order + 1, dtype=x.dtype))[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    c = scipy.linalg.lstsq(lhs, edge, cond=s.shape[0] * np.finfo(x.dtype).eps)[0]
    c = (c.T / scale).T
    at = at.reshape(-1, 1)
    values = np.zeros_like(at)
    for j in range(c.shape[0]):
        values = values * at + c[j, ...]
    return values / 1.0


def savgol_filter(x, window: int, order: int) -> np.ndarray:
    """Savitzky-Golay smoothing along axis 0, the ends by a polynomial fit (mode "interp").

    Parameters
    ----------
    x : (N,) or (N, m) array_like
        Samples along axis 0.
    window : int
        Odd window length, at most N.
    order : int
        Polynomial order, below ``window``.

    Returns
    -------
    ndarray
        Same shape as ``x``: ``scipy.signal.savgol_filter(x, window, order, axis=0,
        mode="interp")``.
    """
    from scipy.ndimage import convolve1d

    x = np.asarray(x)
    if x.dtype != np.float64 and x.dtype != np.float32:
        x = x.astype(np.float64)
    if window % 2 != 1 or not 0 <= order < window or window > x.shape[0]:
        raise ValueError(f"savgol_filter: window {window}, order {order}, {x.shape[0]} samples")
    y = convolve1d(x, _coefficients(window, order), axis=0, mode="constant")
    half, n = window // 2, x.shape[0]
    shape = (half, *x.shape[1:])
    at = np.arange(0, half, dtype=x.dtype)
    y[:half] = _edge(x, 0, window, order, at).reshape(shape)
    at = np.arange(n - half - (n - window), window, dtype=x.dtype)
    y[n - half :] = _edge(x, n - window, n, order, at).reshape(shape)
    return y
