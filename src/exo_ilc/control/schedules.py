"""Step-function gain schedules, the paper's M(|se|), M'(|s ed|), M''(|s edd|) (eq. 21, Fig. 5).

A schedule is data: ascending thresholds and one value per band. The paper's table for M'
leaves a band empty (0.2 < |se| < 0.5); such a hole is written as NaN and must be resolved
by a documented rule before the schedule is used.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from exo_ilc.checks import shown, to_float, vector, where
from exo_ilc.errors import ExoIlcInputError

__all__ = ["StepSchedule", "AT_THRESHOLD", "HOLE_FILL", "schedule_table"]

#: Which band owns an argument exactly equal to a threshold.
AT_THRESHOLD = ("upper", "lower")
#: How a band left empty by the table (NaN) is filled: from the band below or above.
HOLE_FILL = ("lower", "upper")


@dataclass(frozen=True)
class StepSchedule:
    """A piecewise-constant function of a non-negative argument.

    Parameters
    ----------
    thresholds : sequence of float
        Strictly ascending band edges ``t_1 < ... < t_m``.
    values : sequence of float
        ``m + 1`` values: ``values[0]`` below ``t_1``, ``values[j]`` between ``t_j`` and
        ``t_{j+1}``, ``values[m]`` above ``t_m``. NaN marks a band the source leaves empty.
    at_threshold : {"upper", "lower"}
        An argument equal to a threshold takes the value of the band above ("upper": the
        paper's ``>=`` in the first row of each table) or below.

    Examples
    --------
    >>> M = StepSchedule((0.1, 0.5), (0.001, 0.005, 0.09))
    >>> M(np.array([0.05, 0.1, 0.3, 0.5, 2.0])).tolist()
    [0.001, 0.005, 0.005, 0.09, 0.09]
    """

    thresholds: tuple[float, ...]
    values: tuple[float, ...]
    at_threshold: str = "upper"

    def __post_init__(self):
        th = tuple(to_float(x, f"threshold {i + 1}") for i, x in enumerate(self.thresholds))
        vals = tuple(to_float(v, f"schedule value {i + 1}") for i, v in enumerate(self.values))
        object.__setattr__(self, "thresholds", th)
        object.__setattr__(self, "values", vals)
        if len(vals) != len(th) + 1:
            raise ExoIlcInputError(
                f"a step schedule with {len(th)} thresholds needs {len(th) + 1} values, "
                f"got {len(vals)}"
            )
        if any(not math.isfinite(t) or t < 0 for t in th) or any(
            b <= a for a, b in zip(th, th[1:], strict=False)
        ):
            raise ExoIlcInputError(f"thresholds must be finite, >= 0, ascending: {th}")
        if any(math.isinf(v) or (not math.isnan(v) and v < 0) for v in vals):
            raise ExoIlcInputError(f"schedule values must be finite and >= 0: {vals}")
        if all(math.isnan(v) for v in vals):
            raise ExoIlcInputError("a step schedule needs at least one value")
        if self.at_threshold not in AT_THRESHOLD:
            raise ExoIlcInputError(
                f"at_threshold must be one of {AT_THRESHOLD}, got {self.at_threshold!r}"
            )

    def __str__(self) -> str:
        """The bands as a listing shows them: ``0.001, from 0.1: 0.005, from 0.5: 0.09``."""
        parts = [f"{self.values[0]:g}"]
        for t, v in zip(self.thresholds, self.values[1:], strict=True):
            parts.append(f"from {t:g}: {v:g}")
        return ", ".join(parts)

    @property
    def has_hole(self) -> bool:
        """Whether some band has no value (NaN)."""
        return any(math.isnan(v) for v in self.values)

    def filled(self, hole: str) -> StepSchedule:
        """Resolve empty bands with the nearest defined band below ("lower") or above ("upper").

        Parameters
        ----------
        hole : {"lower", "upper"}
            Which neighbouring band fills an empty one.
        """
        if hole not in HOLE_FILL:
            raise ExoIlcInputError(f"hole fill must be one of {HOLE_FILL}, got {hole!r}")
        vals = self.values
        defined = [j for j, v in enumerate(vals) if not math.isnan(v)]
        out = []
        for j, v in enumerate(vals):
            if not math.isnan(v):
                out.append(v)
                continue
            below = [i for i in defined if i < j]
            above = [i for i in defined if i > j]
            # The nearest defined band on the chosen side; at an edge, the other side.
            if hole == "lower":
                src = below[-1] if below else above[0]
            else:
                src = above[0] if above else below[-1]
            out.append(vals[src])
        return StepSchedule(self.thresholds, tuple(out), self.at_threshold)

    def with_boundary(self, at_threshold: str) -> StepSchedule:
        """The same schedule with another boundary rule.

        Parameters
        ----------
        at_threshold : str
            Which band a value exactly at a threshold belongs to (as in the constructor).
        """
        return StepSchedule(self.thresholds, self.values, at_threshold)

    def __call__(self, x) -> np.ndarray:
        """Evaluate at ``x`` (any shape, >= 0); raises if ``x`` falls into an unfilled hole.

        Parameters
        ----------
        x : float or array_like
            Schedule argument(s), >= 0.
        """
        if isinstance(x, float | np.floating) and not math.isnan(x):  # the law's case
            find = bisect.bisect_right if self.at_threshold == "upper" else bisect.bisect_left
            value = self.values[find(self.thresholds, x)]
            if math.isnan(value):
                raise ExoIlcInputError(
                    "the schedule has a band without a value (NaN); resolve it with filled()"
                )
            return np.float64(value)
        x = np.asarray(x, dtype=float)
        side = "right" if self.at_threshold == "upper" else "left"
        band = np.searchsorted(np.asarray(self.thresholds), x, side=side)
        out = np.asarray(self.values)[band]
        if np.any(np.isnan(out)) and not np.any(np.isnan(x)):
            raise ExoIlcInputError(
                "the schedule has a band without a value (NaN); resolve it with filled()"
            )
        return out

    @classmethod
    def from_table(cls, thresholds: Sequence[float], values: Sequence[float], **kw):
        """Same as the constructor; reads naturally next to a TOML table.

        Parameters
        ----------
        thresholds, values : sequence of float
            As in the constructor.
        **kw
            Further constructor arguments.
        """
        return cls(tuple(thresholds), tuple(values), **kw)


_THRESHOLDS = vector(lo=0.0)
_VALUES = vector(lo=0.0, allow_nan=True)


def schedule_table(value, path: tuple, default: StepSchedule | None = None) -> StepSchedule:
    """A step schedule written as a table, ``{thresholds = [...], values = [...]}``, checked.

    The check of a law parameter that is a schedule (the paper's M, M', M'': a
    :class:`~exo_ilc.control.lawspec.Param` with ``table``), whatever file it was read from.

    Parameters
    ----------
    value : mapping or StepSchedule
        The table (either key may be left out when ``default`` is given), or a schedule.
    path : tuple of str
        Where it sits, named in an error (``("paper.toml: law.M",)``).
    default : StepSchedule, optional
        What a key the table leaves out is taken from.

    Returns
    -------
    StepSchedule

    Examples
    --------
    >>> print(schedule_table({"thresholds": [0.1], "values": [1.0, 2.0]}, ("M",)))
    1, from 0.1: 2
    >>> schedule_table({"thresholds": [0.1], "values": [1.0]}, ("M",))
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: M: a step schedule with 1 thresholds needs 2 values, got 1
    """
    if isinstance(value, StepSchedule):
        return value
    keys = {"thresholds", "values"}
    if not isinstance(value, Mapping) or not set(value) <= keys:
        raise ExoIlcInputError(
            f"{where(path)}: expected a table of thresholds and values, got {shown(value)}"
        )
    given = {"thresholds": None, "values": None}
    if default is not None:
        given = {"thresholds": list(default.thresholds), "values": list(default.values)}
    given.update({k: list(v) if isinstance(v, tuple) else v for k, v in value.items()})
    if any(v is None for v in given.values()):
        missing = next(k for k, v in given.items() if v is None)
        raise ExoIlcInputError(f"{where(path)}: {missing}: missing")
    thresholds = _THRESHOLDS(given["thresholds"], (*path, "thresholds"))
    values = _VALUES(given["values"], (*path, "values"))
    try:
        return StepSchedule.from_table(thresholds, values)
    except ExoIlcInputError as exc:
        raise ExoIlcInputError(f"{where(path)}: {exc}") from None
