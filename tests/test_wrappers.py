"""The wrappers around a law. The torque guard: never a feedforward over a limit, never a
refusal, and an optional bound on the change of feedforward torque between two trials (checked
with the torque recomputed by Pinocchio's RNEA along the reference, as a session computes
tau_ff). Anti-windup through the coupling, on the fatigue scenario and in freeze mode; the
forgetting option."""

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.control.base import LearningUpdate, PDFeedback, TrialData
from exo_ilc.control.laws import PDType
from exo_ilc.control.torque_limits import TorqueMap, project_feedforward
from exo_ilc.control.wrappers import AntiWindup, Forgetting, TorqueGuard
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.torque_map import torque_map_along
from exo_ilc.urdf import default_urdf


@pytest.fixture(scope="module")
def along_reference():
    """The paper's arm along a 1 s reach, the map a session's tau_ff is taken through."""
    arm = ArmModel.load(default_urdf())
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 1.0, 4e-3)
    limit = np.array([4.0, 3.5, 1.1])
    return arm, ref, torque_map_along(arm, ref.q, ref.qd, limit)


def _tau_ff(arm, ref, u_ff):
    model = arm.model
    data = model.createData()
    return np.array(
        [pin.rnea(model, data, q, v, u) for q, v, u in zip(ref.q, ref.qd, u_ff, strict=True)]
    )


class Jump:
    """A law whose update asks for far more torque than the actuators have."""

    name = "jump"
    n = 3

    def __init__(self, step):
        self.step = step

    def update(self, trial):
        return LearningUpdate(trial.u_ff + self.step, {"seen": np.ones(3)})


def _trial(ref, u_ff):
    z = np.zeros_like(ref.q)
    return TrialData(ref.t, ref.q, ref.qd, ref.qdd, u_ff, u_ff, ref.q, ref.qd, ref.qdd, tau=z)


def test_every_update_is_within_the_limits_and_none_is_refused(along_reference):
    arm, ref, tmap = along_reference
    guard = TorqueGuard(Jump(80.0), tmap)  # +80 rad/s^2: 55-65 N m over the 4 N m limit
    u = np.zeros_like(ref.q)
    for _ in range(5):  # trial after trial: a feedforward every time, never over
        raw = _tau_ff(arm, ref, u + 80.0)
        assert (np.abs(raw) > tmap.limit).sum() > 0  # the law's own update is over
        up = guard.update(_trial(ref, u))
        tau = _tau_ff(arm, ref, up.u_ff)
        assert (np.abs(tau) > tmap.limit).sum() == 0
        assert up.info["seen"].tolist() == [1.0, 1.0, 1.0]  # the law's record is kept
        assert up.info["guard_projected_samples"].sum() > 0
        u = up.u_ff
    # the best feasible one: the clipped torque, nearest in the torque metric
    want = np.clip(tmap.torque(u + 80.0), -tmap.limit, tmap.limit)
    np.testing.assert_allclose(tmap.torque(u), want, atol=1e-7)


def test_a_feasible_update_passes_bit_for_bit(along_reference):
    arm, ref, tmap = along_reference
    lim = np.abs(tmap.torque(np.zeros_like(ref.q))).max(axis=0)
    roomy = TorqueMap(tmap.A, tmap.c, 2 * lim + 1.0)
    fb = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
    trial = _trial(ref, np.zeros_like(ref.q))
    trial = TrialData(*(getattr(trial, f) for f in ("t", "q", "qd", "qdd", "u", "u_ff")),
                      ref.q + 0.01, ref.qd, ref.qdd)  # fmt: skip
    inner = PDType(fb.kp, fb.kv).update(trial)
    up = TorqueGuard(PDType(fb.kp, fb.kv), roomy).update(trial)
    np.testing.assert_array_equal(up.u_ff, inner.u_ff)
    assert up.info["guard_projected_samples"].sum() == 0


def test_the_change_of_feedforward_torque_is_bounded(along_reference):
    arm, ref, tmap = along_reference
    guard = TorqueGuard(Jump(80.0), tmap, max_change=[0.5, 0.25, 0.1])
    u = np.zeros_like(ref.q)
    before = _tau_ff(arm, ref, u)
    start = np.abs(before) <= tmap.limit  # samples that start within the limits
    for _ in range(3):
        u_next = guard.update(_trial(ref, u)).u_ff
        after = _tau_ff(arm, ref, u_next)
        change = np.abs(after - before)
        assert np.all((change <= np.array([0.5, 0.25, 0.1]) + 1e-9)[start])
        assert (np.abs(after) > tmap.limit).sum() == 0  # the limit comes first
        assert np.any(change > 0.09)  # it did move
        u, before = u_next, after
        start = np.ones_like(start)
    # off by default: the same law without the bound moves further in one trial
    free = TorqueGuard(Jump(80.0), tmap).update(_trial(ref, np.zeros_like(ref.q))).u_ff
    assert np.abs(_tau_ff(arm, ref, free) - _tau_ff(arm, ref, 0 * free)).max() > 1.0


def test_feasible_is_the_projection_a_session_can_call(along_reference):
    arm, ref, tmap = along_reference
    guard = TorqueGuard(PDType(1.0, 1.0), tmap)
    u = np.full_like(ref.q, 200.0)
    u[5, 1] = np.nan  # a non-finite update sample takes the last feedforward's value
    last = np.zeros_like(ref.q)
    out = guard.feasible(u, previous=last)
    assert np.all(np.isfinite(out))
    assert (np.abs(_tau_ff(arm, ref, out)) > tmap.limit).sum() == 0
    np.testing.assert_array_equal(out, project_feedforward(np.where(np.isnan(u), 0.0, u), tmap))
    with pytest.raises(ExoIlcInputError, match="non-finite feedforward"):
        guard.feasible(u)
    along_trial = TorqueGuard(PDType(1.0, 1.0), lambda trial: tmap)
    with pytest.raises(ExoIlcInputError, match="pass the trial"):
        along_trial.feasible(out)
    assert guard.describe()["torque_guard"] == {"max_change": None}


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (0.0, r"max_change \(N m\): 0.0 is outside \(0, inf\]"),
        (-1.0, r"max_change \(N m\): -1.0 is outside"),
        (np.nan, r"max_change \(N m\): nan is not finite"),
        ([1.0, 2.0], "expected one number or 3 numbers"),
        ("1", "expected a number"),
    ],
)
def test_the_change_bound_is_checked(along_reference, value, message):
    with pytest.raises(ExoIlcInputError, match=message):
        TorqueGuard(PDType(1.0, 1.0), along_reference[2], max_change=value)


def test_project_holds_the_torque_of_a_clipped_joint_through_the_coupling():
    # Two coupled joints, one sample: joint 0's torque was clipped at +limit in the last
    # trial. The inner law's step raises joint 1's acceleration only, which through the
    # off-diagonal of A asks joint 0 for more torque; u_ff + step is still well inside the
    # projection's box, so the projection alone lets it through (windup through the
    # coupling). With anti-windup the torque change of joint 0 is zero, joint 1's is kept.
    A = np.broadcast_to(np.array([[2.0, 0.8], [0.8, 1.0]]), (3, 2, 2))
    tmap = TorqueMap(A, np.zeros((3, 2)), [10.0, 10.0])
    t = np.array([0.0, 0.1, 0.2])
    z = np.zeros((3, 2))
    u_ff = np.full((3, 2), 0.5)
    tau = np.full((3, 2), 0.2)
    tau[0, 0] = 1.0  # sample 0: joint 0 at its (last trial's) limit
    sat = np.zeros((3, 2), bool)
    sat[0, 0] = True
    trial = TrialData(t, z, z, z, u_ff + 0.2, u_ff, z, z, z, tau=tau, saturated=sat)

    def law(delta):
        class Step:
            name = "step"
            n = 2

            def initial(self, *a):
                return z

            def update(self, tr):
                return LearningUpdate(tr.u_ff + np.asarray(delta, float))

        return AntiWindup(Step(), "project", lambda trial: tmap)

    out = law([0.0, 1.0]).update(trial).u_ff
    dtau = np.einsum("kij,kj->ki", A, out - u_ff)
    assert dtau[0, 0] == pytest.approx(0.0, abs=1e-12)  # held (0.8 without the fix)
    assert dtau[0, 1] == pytest.approx(1.0)  # joint 1's torque change kept
    np.testing.assert_allclose(out[1:], u_ff[1:] + [0.0, 1.0])  # unclipped samples learn
    # an unwinding step (less torque on joint 0) is let through unchanged
    np.testing.assert_allclose(law([-1.0, 0.0]).update(trial).u_ff, u_ff + [-1.0, 0.0])


@pytest.mark.slow
def test_no_windup_on_fatigue_for_norm_optimal():
    # The case the projection alone missed: norm_optimal on the fatigue scenario (limits
    # falling 3 % a trial), 50 trials of the 5 s motion: its elbow feedforward grew 57 %
    # over trials 25-50 (trial 50 against trials 1-10); with the torque-space hold it does
    # not grow on any joint (measured ratios 0.91, 0.28, 0.11).
    from exo_ilc.studies.cases import run_case

    run = run_case("norm_optimal", "fatigue", 50).run
    assert run.stopped is None
    ff = run.records["peak_abs_feedforward"]
    assert np.all(ff[-1] <= 1.05 * ff[:10].max(axis=0))


def test_freeze_keeps_saturated_samples_unless_they_unwind():
    N = 5
    t = np.linspace(0, 0.4, N)
    z = np.zeros((N, 1))
    sat = np.zeros((N, 1), bool)
    sat[1:3] = True
    tau = np.ones((N, 1))
    tau[2] = -1.0
    trial = TrialData(t, z, z, z, z, np.full((N, 1), 5.0), z, z, z, tau=tau, saturated=sat)

    class Step:
        name = "step"
        n = 1

        def initial(self, *a):
            return z

        def update(self, tr):
            return LearningUpdate(tr.u_ff + 1.0)

    out = AntiWindup(Step()).update(trial).u_ff[:, 0]
    # sample 1 saturated at +limit, step +1 would push further: frozen; sample 2 saturated
    # at -limit, the +1 step unwinds: let through; the rest learn
    np.testing.assert_array_equal(out, [6.0, 5.0, 6.0, 6.0, 6.0])
    with pytest.raises(ExoIlcInputError, match="needs a torque map"):
        AntiWindup(Step(), "project")


def test_forgetting_leaves_slow_inputs_and_forgets_chatter():
    N, dt = 2001, 1e-3
    t = np.arange(N) * dt
    slow = np.sin(2 * np.pi * 0.5 * t)[:, None]
    chatter = ((-1.0) ** np.arange(N))[:, None]
    z = np.zeros((N, 1))

    class Keep:
        name = "keep"

        def initial(self, *a):
            return z

        def update(self, tr):
            return LearningUpdate(tr.u_ff)

    law = Forgetting(Keep(), rate=0.1, cutoff_hz=20.0)
    trial = TrialData(t, z, z, z, z, slow + chatter, z, z, z)
    out = law.update(trial).u_ff
    low = law.update(TrialData(t, z, z, z, z, slow, z, z, z)).u_ff
    np.testing.assert_allclose(low[50:-50], slow[50:-50], atol=1e-4)  # slow: kept
    hf = out - low
    np.testing.assert_allclose(hf[100:-100], 0.9 * chatter[100:-100], atol=1e-3)
    leak = Forgetting(Keep(), rate=0.1, mode="all").update(trial).u_ff
    np.testing.assert_allclose(leak, 0.9 * (slow + chatter))
    with pytest.raises(ExoIlcInputError, match="rate"):
        Forgetting(Keep(), rate=0.0)
