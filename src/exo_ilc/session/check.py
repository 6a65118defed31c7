"""Before trial 1: the session's reference against this patient's ranges, speeds and torques.

:func:`check_session` compares the reference (``DIR/reference.csv``) with the session's arm
(``DIR/arm/arm.urdf``, the patient's model) joint by joint:

* **range**: min and max of q_d against the URDF's joint limits; the margin is the distance
  to the nearer limit, in degrees and as a fraction of the joint's range;
* **speed**: max |qd_d| against the URDF's velocity limits;
* **torque**: the torque the motion needs on the nominal arm, RNEA(q_d, qd_d, qdd_d) (the
  computed torque of eq. 9 with perfect tracking: gravity, inertia and Coriolis terms),
  against the effort limits the session checks every feedforward against
  (``session.json``'s ``effort_limit``: the config's ``[nonlinear] effort_limit``, else the
  URDF's); margin = 1 - peak / limit.

A margin below :data:`WARN_MARGIN` is a warning (a patient heavier than the model, or the
learning's corrections, may need it); a reference beyond a limit is an error. One line per
finding (:meth:`CheckReport.lines`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_ilc.dynamics.rigid_body import inverse_dynamics_along

__all__ = ["WARN_MARGIN", "Finding", "CheckReport", "check_session"]

#: A margin (fraction of the range or of the limit) below which a finding is a warning.
WARN_MARGIN = 0.10


@dataclass(frozen=True)
class Finding:
    """One line of a check.

    Attributes
    ----------
    level : str
        ``ok``, ``warning`` or ``error``.
    joint : str
        The joint's name in the URDF.
    quantity : str
        ``range``, ``speed`` or ``torque``.
    text : str
        The finding, with numbers and units.
    margin : float
        Fraction left (negative: beyond the limit; inf: no limit).
    """

    level: str
    joint: str
    quantity: str
    text: str
    margin: float

    def line(self) -> str:
        """The finding as one line."""
        return f"{self.level}: {self.joint}: {self.quantity}: {self.text}"


@dataclass
class CheckReport:
    """The findings of :func:`check_session`.

    Attributes
    ----------
    root : str
        The session folder.
    findings : list of Finding
    """

    root: str
    findings: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No finding is an error (warnings allowed)."""
        return not any(f.level == "error" for f in self.findings)

    def lines(self) -> list[str]:
        """One line per finding, then a verdict line."""
        n_err = sum(f.level == "error" for f in self.findings)
        n_warn = sum(f.level == "warning" for f in self.findings)
        verdict = "feasible" if n_err == 0 else "NOT feasible"
        tail = f"{self.root}: the reference is {verdict} on this arm ({n_err} error(s), "
        tail += f"{n_warn} warning(s); warning below {WARN_MARGIN:.0%} margin)"
        return [f.line() for f in self.findings] + [tail]

    def to_json(self) -> dict:
        """The report as a JSON-ready dict."""
        return {
            "session": self.root,
            "ok": self.ok,
            "findings": [f.__dict__ for f in self.findings],
        }


def _level(margin: float) -> str:
    if margin < 0:
        return "error"
    return "warning" if margin < WARN_MARGIN else "ok"


def check_session(root) -> CheckReport:
    """Check the session's reference against its arm's ranges, speeds and torque limits.

    Parameters
    ----------
    root : path-like
        The session folder (``exo-ilc session new``).

    Returns
    -------
    CheckReport
        One finding per joint and quantity.

    Raises
    ------
    ExoIlcInputError
        Not a session, or a damaged one (one line).
    """
    from exo_ilc.session.session import Session

    session = Session.open(root)
    ref, arm = session.reference, session.model
    model = arm.model
    names = [model.names[i] for i in range(1, model.njoints)]
    report = CheckReport(str(session.root))
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    vmax = model.velocityLimit
    tau = inverse_dynamics_along(arm, ref.q, ref.qd, ref.qdd)
    limit = session.effort_limit
    for j, name in enumerate(names):
        qmin, qmax = float(ref.q[:, j].min()), float(ref.q[:, j].max())
        span = float(hi[j] - lo[j])
        room = min(qmin - lo[j], hi[j] - qmax)
        margin = room / span if np.isfinite(span) and span > 0 else float("inf")
        report.findings.append(
            Finding(
                _level(margin),
                name,
                "range",
                f"reference {np.rad2deg(qmin):.1f}..{np.rad2deg(qmax):.1f} deg, limits "
                f"{np.rad2deg(lo[j]):.1f}..{np.rad2deg(hi[j]):.1f} deg, margin "
                f"{np.rad2deg(room):.1f} deg ({margin:.0%} of the range)",
                float(margin),
            )
        )
        speed = float(np.abs(ref.qd[:, j]).max())
        if np.isfinite(vmax[j]) and vmax[j] > 0:
            m = 1.0 - speed / float(vmax[j])
            text = f"peak |qd_d| {speed:.3g} rad/s, limit {vmax[j]:.3g} rad/s, margin {m:.0%}"
        else:
            m, text = float("inf"), f"peak |qd_d| {speed:.3g} rad/s, no velocity limit"
        report.findings.append(Finding(_level(m), name, "speed", text, float(m)))
        peak = float(np.abs(tau[:, j]).max())
        k = int(np.abs(tau[:, j]).argmax())
        m = 1.0 - peak / float(limit[j]) if limit[j] > 0 else float("-inf")
        report.findings.append(
            Finding(
                _level(m),
                name,
                "torque",
                f"peak |tau| along the reference {peak:.3g} N m at t = {ref.t[k]:.3g} s on the "
                f"nominal arm, effort limit {limit[j]:.3g} N m, margin {m:.0%}",
                float(m),
            )
        )
    return report
