"""exo_ilc.control.sgn_pdd2: the paper's law against updates computed by hand on a tiny grid."""

import numpy as np
import pytest

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.schedules import StepSchedule
from exo_ilc.control.sgn_pdd2 import SgnPDD2, SgnPDD2Options
from exo_ilc.errors import ExoIlcInputError

# One joint, five samples, dt = 0.5 s.
T = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
E = np.array([0.2, -0.1, 0.0, 0.3, 0.4])  # e = q_d - q
ED = np.array([-1.0, 1.0, 2.0, -3e-10, 0.5])
EDD = np.array([0.0, 0.0, -2.0, 1.0, 1.0])
U = np.array([1.0, 2.0, 3.0, 4.0, 5.0])  # whole input applied
UFF = np.array([0.5, 0.5, 0.5, 0.5, 0.5])

# Tables in the paper's shape but with round values to compute by hand.
M = StepSchedule((0.1, 0.5), (1.0, 2.0, 3.0))
M1 = StepSchedule((1.0, 2.0, 3.0), (10.0, 20.0, float("nan"), 40.0))
M2 = StepSchedule((0.5, 1.0), (100.0, 200.0, 300.0))


def trial():
    col = lambda a: a[:, None]  # noqa: E731
    q_ref = np.zeros((5, 1))
    return TrialData(
        t=T,
        q=col(-E),
        qd=col(-ED),
        qdd=col(-EDD),
        u=col(U),
        u_ff=col(UFF),
        q_ref=q_ref,
        qd_ref=q_ref,
        qdd_ref=q_ref,
    )


def test_one_update_default_options_by_hand():
    law = SgnPDD2(M, M1, M2, n=1)
    up = law.update(trial())
    # Integral (trapezoid, dt = 0.5): se = 0.25*(0.2 + 2*(-0.1 + 0 + 0.3) + 0.4) = 0.25
    assert up.info["se"][0] == pytest.approx(0.25)
    # sed = 0.25*(-1 + 2*(1 + 2 - 3e-10) + 0.5) = 1.375 ; sedd = 0.25*(0 + 2*(0 - 2 + 1) + 1) = -0.25
    assert up.info["sed"][0] == pytest.approx(1.375)
    assert up.info["sedd"][0] == pytest.approx(-0.25)
    # M(0.25) = 2, M'(1.375) = 20, M''(0.25) = 100
    assert (up.info["M"][0], up.info["M1"][0], up.info["M2"][0]) == (2.0, 20.0, 100.0)
    # sgn(e) = [1,-1,0,1,1]; sgn(ed) = [-1,1,1,0 (deadband),1]; sgn(edd) = [0,0,-1,1,1]
    expected = U + 2 * np.array([1, -1, 0, 1, 1]) + 20 * np.array([-1, 1, 1, 0, 1])
    expected = expected + 100 * np.array([0, 0, -1, 1, 1])
    np.testing.assert_allclose(up.u_ff[:, 0], expected)


def test_feedforward_base_plain_sums_and_printed_argument():
    opts = SgnPDD2Options(
        base="feedforward", error_sum="sum", schedule_argument="error_sum", sign_deadband=0.0
    )
    up = SgnPDD2(M, M1, M2, n=1, options=opts).update(trial())
    # Plain sums: se = 0.8; all schedules evaluated at |se| = 0.8: M = 3, M' = 10, M'' = 200.
    assert up.info["se"][0] == pytest.approx(0.8)
    assert (up.info["M"][0], up.info["M1"][0], up.info["M2"][0]) == (3.0, 10.0, 200.0)
    sgn_ed = np.array([-1, 1, 1, -1, 1])  # no deadband: -3e-10 counts
    expected = UFF + 3 * np.sign(E) + 10 * sgn_ed + 200 * np.sign(EDD)
    np.testing.assert_allclose(up.u_ff[:, 0], expected)


def test_hole_option_fills_M_prime():
    tr = trial()
    # Make |sed| land in the hole (2, 3): scale ed so that the trapezoid gives 2.75.
    tr2 = TrialData(tr.t, tr.q, tr.qd * 2, tr.qdd, tr.u, tr.u_ff, tr.q_ref, tr.qd_ref, tr.qdd_ref)
    low = SgnPDD2(M, M1, M2, 1, SgnPDD2Options(hole="lower")).update(tr2)
    high = SgnPDD2(M, M1, M2, 1, SgnPDD2Options(hole="upper")).update(tr2)
    assert abs(low.info["sed"][0]) == pytest.approx(2.75)
    assert low.info["M1"][0] == 20.0 and high.info["M1"][0] == 40.0


def test_acceleration_by_differentiation():
    opts = SgnPDD2Options(acceleration="differentiate")
    up = SgnPDD2(M, M1, M2, n=1, options=opts).update(trial())
    edd = np.gradient(ED, T)
    assert up.info["sedd"][0] == pytest.approx(np.trapezoid(edd, T))


def test_initial_input_options():
    qdd = np.arange(10.0).reshape(5, 2)
    law = SgnPDD2(M, M1, M2, n=2)
    assert np.all(law.initial(T, qdd, qdd, qdd) == 0)
    law = SgnPDD2(M, M1, M2, n=2, options=SgnPDD2Options(initial_input="reference"))
    np.testing.assert_array_equal(law.initial(T, qdd, qdd, qdd), qdd)


def test_pd_feedback():
    fb = PDFeedback([10, 25, 2], [4.6, 15, 6])
    np.testing.assert_allclose(fb(np.array([1.0, 2, 3]), np.array([1.0, 0, -1])), [14.6, 50, 0])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"base": "all"}, "option 'base'"),
        ({"error_sum": "mean"}, "option 'error_sum'"),
        ({"sign_deadband": -1.0}, "sign_deadband"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ExoIlcInputError, match=match):
        SgnPDD2Options(**kwargs)


def test_bad_trial_data_shapes():
    tr = trial()
    with pytest.raises(ExoIlcInputError, match="'u' must have shape"):
        TrialData(
            tr.t, tr.q, tr.qd, tr.qdd, np.zeros((4, 1)), tr.u_ff, tr.q_ref, tr.qd_ref, tr.qdd_ref
        )
    with pytest.raises(ExoIlcInputError, match="law is for 3 joints"):
        SgnPDD2(M, M1, M2, n=3).update(tr)
    with pytest.raises(ExoIlcInputError, match="Kp and Kv must be >= 0"):
        PDFeedback([-1.0], [1.0])


def test_ilc_module_never_imports_pinocchio_or_the_simulator():
    import ast
    from pathlib import Path

    import exo_ilc.control.base as base
    import exo_ilc.control.registry as registry
    import exo_ilc.control.schedules as sched
    import exo_ilc.control.sgn_pdd2 as ilc

    for mod in (ilc, sched, base, registry):
        tree = ast.parse(Path(mod.__file__).read_text())
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names.add(node.module or "")
        assert not any(
            n.startswith(("pinocchio", "exo_ilc.sim", "exo_ilc.dynamics")) for n in names
        )


def test_compiled_update_equals_the_numpy_expression():
    """The one-pass compiled update (uniform grid, integral sums, plant acceleration) against
    the readable NumPy form of eq. (12)-(13) on a random 3-joint trial."""
    from exo_ilc.control.sgn_pdd2 import error_sums, sign_with_deadband

    rng = np.random.default_rng(3)
    N, n = 400, 3
    t = np.linspace(0.0, 2.0, N)
    sig = [rng.normal(0.0, s, (N, n)) for s in (0.05, 0.3, 1.0, 2.0, 2.0, 0.01, 0.1, 0.5)]
    q, qd, qdd, u, u_ff, q_ref, qd_ref, qdd_ref = sig
    qd[5] = qd_ref[5]  # exactly zero errors take no step (dead band)
    data = TrialData(t, q, qd, qdd, u, u_ff, q_ref, qd_ref, qdd_ref)
    sched = StepSchedule((0.01, 0.05), (0.001, 0.005, 0.09))
    for base in ("total", "feedforward"):
        law = SgnPDD2(sched, sched, sched, n=n, options=SgnPDD2Options(base=base))
        got = law.update(data)
        e, ed, edd, se, sed, sedd = error_sums(data, "integral", "plant")
        m, m1, m2 = law.gains(se, sed, sedd)
        sgn, tol = sign_with_deadband, law.options.sign_deadband
        start = u if base == "total" else u_ff
        want = start + sgn(e, tol) * m + sgn(ed, tol) * m1 + sgn(edd, tol) * m2
        np.testing.assert_allclose(got.u_ff, want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.info["se"], se, rtol=1e-12)
        np.testing.assert_allclose(got.info["sedd"], sedd, rtol=1e-12)
