"""The paper's linearized plant, eq. (18): ``qdd = u + eta`` per joint, simulated exactly.

The acceleration is constant over a zero-order-hold step, so the exact double-integrator
step is one line; a compiled (numba) kernel runs the whole trial in one pass, with no
per-sample Python.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from exo_ilc.control.base import TrialData
from exo_ilc.disturbance import Disturbance
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.plant import (
    Plant,
    PlantSpec,
    StateBound,
    TrialResult,
    check_trial_inputs,
    diverged,
    initial_state,
    register_plant,
)

__all__ = ["LinearizedPlant"]


@njit(cache=True)
def _linear_trial(u_ff, q_ref, qd_ref, eta, kp, kv, q0, qd0, dt, max_q, max_qd, q, qd, u, qdd):
    """One trial of eq. (18) under sampled PD with ZOH, in place; first bad sample or -1.

    Per joint and sample: ``u = u_ff + kp (q_d - q) + kv (qd_d - qd)``, ``a = u + eta`` held
    over the step, and the exact double-integrator step ``q += dt qd + dt^2 a / 2``,
    ``qd += dt a``. One pass over the arrays, no temporaries (the plain-loop reference is in
    the tests).
    """
    N, n = u_ff.shape
    h2 = 0.5 * dt * dt
    for j in range(n):
        x, v = q0[j], qd0[j]
        for k in range(N):
            q[k, j] = x
            qd[k, j] = v
            uk = u_ff[k, j] + kp[j] * (q_ref[k, j] - x) + kv[j] * (qd_ref[k, j] - v)
            a = uk + eta[k, j]
            u[k, j] = uk
            qdd[k, j] = a
            x = x + dt * v + h2 * a
            v = v + dt * a
    for k in range(N):
        for j in range(n):
            x, v = q[k, j], qd[k, j]
            if not (abs(x) <= max_q and abs(v) <= max_qd):  # also NaN
                return k
    return -1


class LinearizedPlant(Plant):
    """The feedback-linearized arm of eq. (18), ``qdd_j = u_j + eta_j``, simulated exactly.

    Parameters
    ----------
    n : int
        Number of joints.
    disturbance : Disturbance, optional
        eta(t) of eq. (19); default none.
    bound : StateBound, optional

    Notes
    -----
    With u and eta held over a step the acceleration is constant, so
    ``q+ = q + dt qd + dt^2 a / 2``, ``qd+ = qd + dt a`` is exact. Each joint's closed loop is
    then the second-order discrete system of
    :func:`~exo_ilc.control.lifted.closed_loop_filters`, the model the lifted analysis uses.
    """

    name = "linearized"

    def __init__(self, n: int = 3, disturbance: Disturbance | None = None, bound=None):
        self.n = n
        self.disturbance = disturbance if disturbance is not None else Disturbance.zero(n)
        if self.disturbance.n != n:
            raise ExoIlcInputError(f"disturbance is for {self.disturbance.n} joints, need {n}")
        self.bound = bound or StateBound()

    def run_trial(self, u_ff, reference, feedback, x0=None, eta=None) -> TrialResult:
        """One trial of the PD-closed linearized loop (eq. 18) by the compiled integrator.

        Overrides :meth:`Plant.run_trial`.
        """
        u_ff = check_trial_inputs(self.n, u_ff, reference, feedback, eta)
        eta = self._eta(reference, eta)
        q0, qd0 = initial_state(reference, x0)
        q, qd, u, qdd = (np.empty_like(u_ff) for _ in range(4))
        bad = _linear_trial(
            u_ff, reference.q, reference.qd, eta, feedback.kp, feedback.kv, q0, qd0,
            reference.dt, self.bound.max_abs_q, self.bound.max_abs_qd, q, qd, u, qdd,
        )  # fmt: skip
        if bad >= 0:
            raise diverged(self.name, self.bound, reference, bad)
        data = TrialData(reference.t, q, qd, qdd, u, u_ff, reference.q, reference.qd, reference.qdd)
        return TrialResult(data)

    def describe(self) -> dict:
        """Name and the disturbance's record.

        Overrides :meth:`Plant.describe`.
        """
        return {"name": self.name, "disturbance": self.disturbance.describe()}


def _build(scenario, arms, bound, disturbance) -> LinearizedPlant:
    """The linearized plant of a scenario (eq. 18): its joints, disturbance and bound."""
    return LinearizedPlant(scenario.n_joints, disturbance, bound)


register_plant(
    PlantSpec(
        name="linearized",
        build=_build,
        section=None,
        needs_arms=False,
        playback_arm="nominal",
        patient_torque=False,
        description="the PD-closed loop linearized by exact computed torque (eq. 18)",
        playback_rank=1,
    )
)
