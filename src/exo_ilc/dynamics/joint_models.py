"""Joint torques a rigid-body model leaves out, as regressor columns linear in their parameters.

A real arm adds to ``M(q) qdd + C(q, qd) qd + g(q)`` torques at its joints that inertia
cannot describe. Each part here is ``F(q, qd) phi`` with fixed-shape basis functions F and
parameters phi (N m), so it stands beside Pinocchio's joint-torque regressor in one linear
fit:

* ``"friction"`` -- viscous ``qd_j`` and smooth Coulomb ``tanh(qd_j / eps)`` per joint
  (2 columns a joint);
* ``"passive"`` -- passive elastic moments of muscles and ligaments, rising steeply toward
  the ends of the range (Riener & Edrich 1999, Winters & Stark 1985): per joint a linear
  term and two exponentials of fixed shape, ``exp((q_j - hi_j) / w)`` and
  ``exp((lo_j - q_j) / w)``, and for adjacent joints (bi-articular muscles) the products
  ``q_j q_(j+1)`` on both joints (3 columns a joint, 2 a pair);
* ``"residual"`` -- a smooth function of (q, qd) for what is left: Gaussian radial basis
  functions on a fixed grid of q per joint, plus ``qd_j`` times the same functions; its
  parameters carry a ridge penalty in the fit (:class:`JointModel` ``ridge``).

:func:`joint_columns` evaluates the columns of the chosen parts and their derivatives with
respect to q and qd (the latter for the linearization of the closed loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = ["PARTS", "JointModel", "joint_columns"]

#: The parts a :class:`JointModel` may hold, in the order of its columns.
PARTS = ("friction", "passive", "residual")


@dataclass(frozen=True)
class JointModel:
    """Which joint torques beside inertia are identified, and their basis shapes.

    Attributes
    ----------
    parts : tuple of str
        A subset of :data:`PARTS`.
    lower, upper : tuple of float
        Per joint, the angles (rad) beyond which the passive exponentials rise; default
        -0.5 and 2.5 rad on every joint.
    width : float
        Length (rad) over which a passive exponential grows by e.
    coulomb_velocity : float
        eps (rad/s) of the smooth Coulomb term ``tanh(qd / eps)``.
    centres : int
        Radial basis functions per joint of the residual (on ``[lower, upper]``).
    ridge : float
        Ridge penalty of the residual's parameters, relative to the data rows (see
        :class:`~exo_ilc.dynamics.identification.PatientIdentifier`).
    """

    parts: tuple = PARTS
    lower: tuple | None = None
    upper: tuple | None = None
    width: float = 0.3
    coulomb_velocity: float = 0.05
    centres: int = 5
    ridge: float = 1e-3

    def __post_init__(self):
        bad = [p for p in self.parts if p not in PARTS]
        if bad:
            raise ExoIlcInputError(f"joint model part {bad[0]!r}: must be one of {PARTS}")
        if not (self.width > 0 and self.coulomb_velocity > 0 and self.ridge >= 0):
            raise ExoIlcInputError("joint model width and coulomb_velocity must be > 0, ridge >= 0")
        if not (isinstance(self.centres, int) and self.centres >= 1):
            raise ExoIlcInputError(f"joint model centres must be >= 1, got {self.centres!r}")

    def bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper angles of the n joints (rad).

        Parameters
        ----------
        n : int
            Number of joints.
        """
        lo = np.full(n, -0.5) if self.lower is None else np.asarray(self.lower, float)
        hi = np.full(n, 2.5) if self.upper is None else np.asarray(self.upper, float)
        if lo.shape != (n,) or hi.shape != (n,) or not np.all(hi > lo):
            raise ExoIlcInputError(f"joint model lower/upper must be {n} angles with upper > lower")
        return lo, hi

    def names(self, n: int, joints=None) -> tuple[str, ...]:
        """Column names, ``part:joint.term``, in column order.

        Parameters
        ----------
        n : int
            Number of joints.
        joints : sequence of str, optional
            Joint names (default ``q1``, ``q2``, ...).
        """
        j = list(joints) if joints is not None else [f"q{i + 1}" for i in range(n)]
        out = []
        for part in self.parts:
            if part == "friction":
                out += [f"friction:{a}.{t}" for a in j for t in ("viscous", "coulomb")]
            elif part == "passive":
                out += [f"passive:{a}.{t}" for a in j for t in ("linear", "upper", "lower")]
                out += [f"passive:{j[i]}*{j[i + 1]}@{j[c]}" for i in range(n - 1)
                        for c in (i, i + 1)]  # fmt: skip
            else:
                out += [f"residual:{a}.rbf{c}" for a in j for c in range(self.centres)]
                out += [f"residual:{a}.qd_rbf{c}" for a in j for c in range(self.centres)]
        return tuple(out)

    def part_of(self, n: int) -> np.ndarray:
        """The part (index into ``parts``) of every column.

        Parameters
        ----------
        n : int
            Number of joints.
        """
        return np.array([self.parts.index(name.split(":")[0]) for name in self.names(n)], dtype=int)


def joint_columns(jm: JointModel, q, qd, derivatives: bool = False):
    """The columns F (S, n, p) of the joint torques ``F phi`` at samples (q, qd).

    Parameters
    ----------
    jm : JointModel
    q, qd : (S, n) arrays
        Positions (rad) and velocities (rad/s).
    derivatives : bool
        Also return dF/dq and dF/dqd, each (S, n, p, n) (the last axis the joint
        differentiated by).

    Returns
    -------
    F : (S, n, p) array
        Torque (N m) on each joint per unit parameter.
    dFq, dFv : (S, n, p, n) arrays
        Only with ``derivatives``.
    """
    q = np.atleast_2d(np.asarray(q, float))
    qd = np.atleast_2d(np.asarray(qd, float))
    S, n = q.shape
    lo, hi = jm.bounds(n)
    cols, dq_cols, dv_cols = [], [], []

    def add(joint, value, dq=None, dv=None):
        """One column acting on ``joint``, with its derivatives (dicts joint -> array)."""
        f = np.zeros((S, n))
        f[:, joint] = value
        gq, gv = np.zeros((S, n, n)), np.zeros((S, n, n))
        for k, v in (dq or {}).items():
            gq[:, joint, k] = v
        for k, v in (dv or {}).items():
            gv[:, joint, k] = v
        cols.append(f)
        dq_cols.append(gq)
        dv_cols.append(gv)

    one = np.ones(S)
    for part in jm.parts:
        if part == "friction":
            for j in range(n):
                add(j, qd[:, j], dv={j: one})
                th = np.tanh(qd[:, j] / jm.coulomb_velocity)
                add(j, th, dv={j: (1 - th**2) / jm.coulomb_velocity})
        elif part == "passive":
            w = jm.width
            for j in range(n):
                add(j, q[:, j], dq={j: one})
                up = np.exp(np.minimum((q[:, j] - hi[j]) / w, 50.0))
                add(j, up, dq={j: up / w})
                down = np.exp(np.minimum((lo[j] - q[:, j]) / w, 50.0))
                add(j, down, dq={j: -down / w})
            for i in range(n - 1):
                for c in (i, i + 1):
                    add(c, q[:, i] * q[:, i + 1], dq={i: q[:, i + 1], i + 1: q[:, i]})
        else:
            m = jm.centres
            for rate in (False, True):
                for j in range(n):
                    centres = np.linspace(lo[j], hi[j], m)
                    s = (hi[j] - lo[j]) / max(m - 1, 1)
                    for c in centres:
                        g = np.exp(-0.5 * ((q[:, j] - c) / s) ** 2)
                        dg = -g * (q[:, j] - c) / s**2
                        if rate:
                            add(j, qd[:, j] * g, dq={j: qd[:, j] * dg}, dv={j: g})
                        else:
                            add(j, g, dq={j: dg})
    F = np.stack(cols, axis=2) if cols else np.zeros((S, n, 0))
    if not derivatives:
        return F
    dFq = np.stack(dq_cols, axis=2) if cols else np.zeros((S, n, 0, n))
    dFv = np.stack(dv_cols, axis=2) if cols else np.zeros((S, n, 0, n))
    return F, dFq, dFv
