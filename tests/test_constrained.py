"""exo_ilc.control.constrained and the anti-windup on the real arm: learning within the
actuators' limits: the effective command, windup with and without anti-windup, the
constrained law over trials, fatigue (the QP, the limit geometry and the wrappers alone:
tests/test_qp.py, test_torque_limits.py, test_wrappers.py; the torque map:
test_torque_map.py; the feasibility check: test_feasibility.py)."""

import numpy as np
import pytest

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.laws import PDType
from exo_ilc.control.torque_limits import effective_command
from exo_ilc.control.wrappers import AntiWindup
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.reference import Reference
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.sim.torque_map import ComputedTorqueMap, FatigueSchedule
from exo_ilc.urdf import default_urdf

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])


@pytest.fixture(scope="module")
def fast():
    """A 1 s motion sampled at 4 ms on the real arm, limits at 80 % of what it needs."""
    arm = ArmModel.load(default_urdf())
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 1.0, 4e-3)
    free = NonlinearPlant(arm, arm).run_trial(np.zeros_like(ref.q), ref, FB)
    return arm, ref, 0.8 * np.abs(free.torque).max(axis=0)


def test_effective_command_reproduces_the_applied_torque(fast):
    arm, ref, lim = fast
    data = (
        NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
        .run_trial(np.zeros_like(ref.q), ref, FB)
        .data
    )
    assert data.saturated.any()
    tmap = ComputedTorqueMap(arm, lim, state_derivatives=False)(data)
    a_eff = effective_command(data, tmap)
    np.testing.assert_allclose(tmap.torque(a_eff), data.tau, atol=1e-9)
    free = ~data.saturated.any(axis=1)
    np.testing.assert_allclose(a_eff[free], data.u[free], atol=1e-9)


def _peak_ff(law, fast, iterations=30):
    arm, ref, lim = fast
    plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
    run = run_learning(plant, law, FB, ref, iterations)
    assert run.stopped is None
    return run.records["peak_abs_feedforward"]


def test_the_plain_law_winds_up_and_the_anti_windup_does_not(fast):
    arm, _, lim = fast
    plain = _peak_ff(PDType(FB.kp, FB.kv), fast)
    # the plain law winds up: its learned feedforward keeps growing under saturation
    assert np.any(plain[-1] > 1.05 * plain[:10].max(axis=0))
    tmap = ComputedTorqueMap(arm, lim, state_derivatives=False)
    guarded = _peak_ff(AntiWindup(PDType(FB.kp, FB.kv), "project", tmap), fast)
    assert np.all(guarded[-1] <= 1.05 * guarded[:10].max(axis=0))


def test_constrained_law_keeps_within_the_limits_and_is_monotone(fast):
    arm, ref, lim = fast
    plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
    law = ConstrainedNormOptimal(FB, ref.dt, len(ref.t), ComputedTorqueMap(arm, lim), margin=0.98)
    run = run_learning(plant, law, FB, ref, 5)
    rms = np.sqrt((run.records["rms_error"] ** 2).mean(axis=1))
    assert run.records["saturated_samples"][0].sum() > 0  # trial 1 (no feedforward) clips
    # re-linearized each trial, the prediction is good enough to stay within the limits
    # from trial 3 on (measured: 331, 155, 0, 0, 0 clipped samples; RMS 0.199, 0.100,
    # 0.0777, 0.0758, 0.0757 rad)
    assert run.records["saturated_samples"][2:].sum() == 0
    assert rms[1] < 0.6 * rms[0]
    assert np.all(np.diff(rms[1:]) <= 0.01 * rms[1:-1])


def test_fatigue_lowers_the_limits_trial_by_trial(fast):
    arm, ref, lim = fast
    fatigue = FatigueSchedule(lim, 0.03)
    plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
    run = run_learning(
        plant, PDType(FB.kp, FB.kv), FB, ref, 3, keep=(1, 2, 3), before_trial=fatigue
    )
    for k in (1, 2, 3):
        peak = np.abs(run.torques[k]).max(axis=0)
        np.testing.assert_allclose(peak, lim * 0.97 ** (k - 1))  # each trial hits its own
    np.testing.assert_allclose(fatigue.next_limit(), lim * 0.97**3)
