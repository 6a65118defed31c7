"""Shape and finiteness checks for joint-space arrays."""

from __future__ import annotations

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = ["as_state"]


def as_state(
    x, n: int, name: str, batch: int | None = None, single: bool | None = None
) -> tuple[np.ndarray, bool]:
    """Return ``x`` as a float array of shape (B, n) and whether it was a single state.

    Parameters
    ----------
    x : array_like
        Shape (n,) or (B, n).
    n : int
        Expected number of joint coordinates.
    name : str
        Name used in error messages (``q``, ``qd``, ...).
    batch : int, optional
        Required batch size (to match another argument).
    single : bool, optional
        Required single/batched form (to match another argument).

    Returns
    -------
    array of shape (B, n), bool

    Raises
    ------
    ExoIlcInputError
        Wrong shape, non-numeric, NaN or Inf entries.
    """
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ExoIlcInputError(f"{name} must be a numeric array: {exc}") from exc
    is_single = a.ndim == 1
    if a.ndim not in (1, 2) or a.shape[-1] != n:
        raise ExoIlcInputError(f"{name} must have shape ({n},) or (B, {n}), got {a.shape}")
    if single is not None and is_single != single:
        raise ExoIlcInputError(
            f"{name} has shape {a.shape}, but the other arguments are "
            f"{'single states' if single else 'batches'}"
        )
    b = a.reshape(1, n) if is_single else a
    if batch is not None and b.shape[0] != batch:
        raise ExoIlcInputError(f"{name} has batch size {b.shape[0]}, expected {batch}")
    if not np.all(np.isfinite(b)):
        bad = np.argwhere(~np.isfinite(b))[0]
        raise ExoIlcInputError(f"{name} contains NaN or Inf (entry {tuple(int(i) for i in bad)})")
    return b, is_single
