"""Learning within the actuators' limits on the real arm: the effective command, windup with
and without anti-windup, the constrained law over trials, the torque map against Pinocchio,
fatigue, the feasibility check and compare_iterations.csv (the QP, the limit geometry and the
wrappers alone: tests/test_qp.py, test_torque_limits.py, test_wrappers.py)."""

import csv

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.constraints import (
    AntiWindup,
    ConstrainedNormOptimal,
    effective_command,
)
from exo_ilc.control.laws import PDType
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.reference import Reference
from exo_ilc.sim.feasibility import check_feasibility
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.plants import NonlinearPlant
from exo_ilc.sim.torque_map import ComputedTorqueMap, FatigueSchedule, torque_map_along
from exo_ilc.urdf import default_urdf

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])


@pytest.fixture(scope="module")
def arm():
    return ArmModel.load(default_urdf())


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


def test_torque_map_matches_pinocchio(arm):
    rng = np.random.default_rng(4)
    q, qd, a = (rng.normal(size=(5, 3)) for _ in range(3))
    tm = torque_map_along(arm, q, qd, [1.0, 1.0, 1.0], a)
    data = arm.model.createData()
    for k in range(5):
        np.testing.assert_allclose(tm.torque(a)[k], pin.rnea(arm.model, data, q[k], qd[k], a[k]))
        h = 1e-6
        for i in range(3):
            dqk = np.zeros(3)
            dqk[i] = h
            fd = (
                pin.rnea(arm.model, data, q[k] + dqk, qd[k], a[k])
                - pin.rnea(arm.model, data, q[k] - dqk, qd[k], a[k])
            ) / (2 * h)
            np.testing.assert_allclose(tm.dq[k][:, i], fd, atol=1e-6)


def _peak_ff(law, fast, iterations=30):
    arm, ref, lim = fast
    plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
    run = run_learning(plant, law, FB, ref, iterations)
    assert run.stopped is None
    return run.records["peak_abs_feedforward"]


def test_windup_today_and_none_with_anti_windup(fast):
    arm, _, lim = fast
    plain = _peak_ff(PDType(FB.kp, FB.kv), fast)
    # today's law winds up: its learned feedforward keeps growing under saturation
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


def test_feasibility_reports_joint_time_and_amount(arm):
    ref = Reference.quintic([np.pi / 2, np.pi / 4, 3.0], 1.0, 1e-3)  # elbow beyond 2.618 rad
    data = arm.model.createData()
    A = np.array(
        [
            (lambda M: np.triu(M) + np.triu(M, 1).T)(pin.crba(arm.model, data, q).copy())
            for q in ref.q
        ]
    )
    n = np.array(
        [pin.nonLinearEffects(arm.model, data, q, v) for q, v in zip(ref.q, ref.qd, strict=True)]
    )
    need = np.einsum("kij,kj->ki", A, ref.qdd) + n
    limit = 0.9 * np.abs(need).max(axis=0)
    found = check_feasibility(arm, ref, limit)
    by = {(v.quantity, v.joint): v for v in found}
    names = arm.joint_names
    pos = by[("position", names[2])]
    upper = arm.model.upperPositionLimit[2]
    first = ref.t[np.flatnonzero(ref.q[:, 2] > upper)[0]]
    assert pos.first_time == pytest.approx(first)
    assert pos.amount == pytest.approx(3.0 - upper) and pos.worst_time == pytest.approx(1.0)
    for j in range(3):
        v = by[("torque", names[j])]
        k = np.abs(need[:, j]).argmax()
        assert v.worst_time == pytest.approx(ref.t[k])
        assert v.amount == pytest.approx(abs(need[k, j]) - limit[j], rel=1e-9)
        assert names[j] in str(v) and "N m" in str(v)
    assert not [v for v in check_feasibility(arm, Reference.quintic([0.1] * 3, 2.0, 1e-3))]


def test_compare_iterations_csv(tmp_path):
    from exo_ilc.scenario import load_scenario
    from exo_ilc.sim.compare import ITERATION_COLUMNS, compare, compare_iterations_csv

    config = load_scenario().config
    config["run"]["duration"] = 0.5
    res = compare(
        ("pd_type", "sgn_pdd2"),
        ("nominal", "fatigue"),
        iterations=2,
        workers=1,
        progress=False,
        config=config,
    )
    rows = list(csv.reader(compare_iterations_csv(res).splitlines()))
    assert (
        rows[0]
        == list(ITERATION_COLUMNS)
        == [
            "law",
            "scenario",
            "plant",
            "iteration",
            "joint",
            "max_abs_error",
            "peak_abs_input",
            "peak_abs_feedforward",
            "saturated_samples",
        ]
    )
    assert len(rows) == 1 + 2 * 2 * 2 * 3
    r0 = res[0].run.records
    first = rows[1]
    assert first[:5] == [res[0].law, res[0].scenario, res[0].plant, "1", "1"]
    assert float(first[7]) == r0["peak_abs_feedforward"][0, 0]
    # trial 1 of pd_type runs without feedforward (u_ff = 0) but with feedback (u != 0)
    trial1 = [r for r in rows[1:] if r[0] == "pd_type" and r[3] == "1"]
    assert all(float(r[7]) == 0.0 and float(r[6]) > 0 for r in trial1)
    trial2 = [r for r in rows[1:] if r[0] == "pd_type" and r[3] == "2"]
    assert all(float(r[7]) > 0 for r in trial2)
    fat = [r for r in rows[1:] if r[1] == "fatigue"]
    assert any(int(r[8]) > 0 for r in fat) and all(r[2] == "nonlinear" for r in fat)
