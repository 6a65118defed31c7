"""Model uncertainties eta(t) as data: per-joint sums of elementary terms.

The paper's eta (eq. 19) is ``eta1 = 0.1 exp(1 - t)``, ``eta2 = 10 - 0.2 t^3``,
``eta3 = 0.2 sin(pi t)``; in this form::

    joint 1: {type = "exp", amplitude = 0.1, rate = -1.0, shift = 1.0}
    joint 2: {type = "poly", coefficients = [10.0, 0.0, 0.0, -0.2]}
    joint 3: {type = "sin", amplitude = 0.2, omega = 3.141592653589793}

The paper's eta is defined for its three joints: a scenario of another arm has none unless its
``[disturbance]`` gives terms per joint, keyed ``joint1 .. jointN`` or by joint name
(:func:`exo_ilc.config.joints.disturbance_terms`).

Term types: ``const`` (value), ``poly`` (coefficients c0, c1, ... of t^0, t^1, ...), ``exp``
(``amplitude * exp(rate * (t - shift))``) and ``sin``
(``amplitude * sin(omega * t + phase)``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = ["Disturbance", "PAPER_DISTURBANCE", "check_terms"]

_TERMS = {
    "const": {"value": 0.0},
    "poly": {"coefficients": None},
    "exp": {"amplitude": None, "rate": None, "shift": 0.0},
    "sin": {"amplitude": None, "omega": None, "phase": 0.0},
}


def _term(term: Mapping, where: str) -> dict:
    if not isinstance(term, Mapping) or "type" not in term:
        raise ExoIlcInputError(f"{where}: a disturbance term is a table with a 'type' key")
    kind = term["type"]
    if kind not in _TERMS:
        raise ExoIlcInputError(f"{where}.type: unknown term {kind!r} (one of {list(_TERMS)})")
    spec = _TERMS[kind]
    unknown = set(term) - set(spec) - {"type"}
    if unknown:
        raise ExoIlcInputError(f"{where}: unknown key {sorted(unknown)[0]!r} for type {kind!r}")
    out = {"type": kind}
    for key, default in spec.items():
        if key not in term:
            if default is None:
                raise ExoIlcInputError(f"{where}.{key}: missing (needed by type {kind!r})")
            out[key] = default
            continue
        value = term[key]
        if key == "coefficients":
            if not isinstance(value, Sequence) or isinstance(value, str) or not value:
                raise ExoIlcInputError(f"{where}.coefficients: a non-empty list of numbers")
            vals = []
            for v in value:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ExoIlcInputError(f"{where}.coefficients: finite numbers only, got {v!r}")
                vals.append(float(v))
            out[key] = vals
        else:
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ExoIlcInputError(f"{where}.{key}: a finite number, got {value!r}")
            out[key] = float(value)
    return out


def check_terms(terms: Sequence[Mapping], where: str) -> list[dict]:
    """Validate one joint's list of terms; errors name ``where[i].key``.

    Parameters
    ----------
    terms : sequence of mapping
        The terms of one joint as read from a scenario.
    where : str
        Key path named in errors.
    """
    return [_term(t, f"{where}[{i}]") for i, t in enumerate(terms)]


class Disturbance:
    """eta(t) per joint, a generalized-acceleration disturbance (rad/s^2), eq. (11), (19).

    Parameters
    ----------
    joints : sequence of sequence of mappings
        ``joints[j]`` is the list of terms of joint j (empty: no disturbance).

    Examples
    --------
    >>> eta = PAPER_DISTURBANCE
    >>> np.round(eta(np.array([0.0, 1.0])), 4).tolist()
    [[0.2718, 10.0, 0.0], [0.1, 9.8, 0.0]]
    """

    def __init__(self, joints: Sequence[Sequence[Mapping]], where: str = "disturbance"):
        self.terms = [check_terms(terms, f"{where}.joint{j + 1}") for j, terms in enumerate(joints)]

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.terms)

    @classmethod
    def zero(cls, n: int) -> Disturbance:
        """No disturbance on n joints.

        Parameters
        ----------
        n : int
            Number of joints.
        """
        return cls([[] for _ in range(n)])

    def __call__(self, t) -> np.ndarray:
        """Samples of eta at times t: shape (N, n).

        Parameters
        ----------
        t : (N,) array
            Sample times (s).
        """
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, self.n))
        for j, terms in enumerate(self.terms):
            for term in terms:
                kind = term["type"]
                if kind == "const":
                    out[:, j] += term["value"]
                elif kind == "poly":
                    out[:, j] += np.polynomial.polynomial.polyval(t, term["coefficients"])
                elif kind == "exp":
                    out[:, j] += term["amplitude"] * np.exp(term["rate"] * (t - term["shift"]))
                else:
                    out[:, j] += term["amplitude"] * np.sin(term["omega"] * t + term["phase"])
        return out

    def describe(self) -> list:
        """The terms, as data."""
        return [list(terms) for terms in self.terms]


PAPER_DISTURBANCE = Disturbance(
    [
        [{"type": "exp", "amplitude": 0.1, "rate": -1.0, "shift": 1.0}],
        [{"type": "poly", "coefficients": [10.0, 0.0, 0.0, -0.2]}],
        [{"type": "sin", "amplitude": 0.2, "omega": math.pi}],
    ]
)
