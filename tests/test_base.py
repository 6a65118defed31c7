"""The learning-law interface: trial data refuses what no law can learn from, and every law
parameter is checked by one helper (one line naming the parameter, never a NumPy or
OverflowError traceback)."""

import re

import numpy as np
import pytest

from exo_ilc.checks import to_float
from exo_ilc.control.assist import AssistForgetting, AssistOptions
from exo_ilc.control.base import PDFeedback, TrialData, as_gain, as_number
from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.laws import PDD2, PDType, PType, QFiltered
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.model_based import Gradient, NormOptimal
from exo_ilc.control.newton import NewtonILC
from exo_ilc.control.schedules import StepSchedule
from exo_ilc.control.sgn_pdd2 import SgnPDD2Options
from exo_ilc.control.wrappers import Forgetting
from exo_ilc.errors import ExoIlcInputError

HUGE = 10**400  # what a TOML file with a 400-digit integer gain gives


def _trial(**change):
    N, n = 6, 3
    t = np.linspace(0.0, 0.5, N)
    z = np.zeros((N, n))
    fields = dict(t=t, q=z, qd=z, qdd=z, u=z, u_ff=z, q_ref=z + 0.1, qd_ref=z, qdd_ref=z)
    fields.update(change)
    return TrialData(**fields)


@pytest.mark.parametrize("name", ["q", "qd", "u_ff", "qdd_ref", "tau"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_trial_data_refuses_non_finite_samples_naming_field_and_sample(name, bad):
    x = np.zeros((6, 3))
    x[4, 1] = bad
    with pytest.raises(ExoIlcInputError) as err:
        _trial(**{name: x})
    msg = str(err.value)
    assert msg.startswith(f"trial data {name!r} is not finite at sample 4 (t = 0.4 s), joint 2")
    assert "\n" not in msg


def test_a_law_never_sees_nan():
    q = np.zeros((6, 3))
    q[2, 0] = np.nan
    with pytest.raises(ExoIlcInputError, match="'q' is not finite at sample 2"):
        PDType(1.0, 1.0).update(_trial(q=q))
    t = np.linspace(0.0, 0.5, 6)
    t[3] = np.nan
    with pytest.raises(ExoIlcInputError, match="time grid is not finite at sample 3"):
        _trial(t=t)
    assert np.all(np.isfinite(PDType(1.0, 1.0).update(_trial()).u_ff))


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: PType([1, 2], n=3), "p_type gp: expected one number or 3 numbers (one per joint), got 2 values"),
        (lambda: PDType(1.0, [[1, 2, 3]], n=3), "pd_type gd: expected one number or 3 numbers (one per joint), got shape (1, 3)"),
        (lambda: PDD2(1.0, 1.0, [1, 2, 3, 4]), "pdd2_linear gdd: expected one number or 3 numbers (one per joint), got 4 values"),
        (lambda: Gradient(lifted_closed_loop(0.01, [1.0, 1.0], [1.0, 1.0], 8), beta=[1, 2, 3]), "gradient beta: expected one number or 2 numbers"),
        (lambda: AssistForgetting([1, 2], 1.0), "aan_forgetting gp: expected one number or 3 numbers"),
    ],
)  # fmt: skip
def test_a_gain_of_the_wrong_shape_names_the_parameter_and_the_shape(build, message):
    with pytest.raises(ExoIlcInputError) as err:
        build()
    assert str(err.value).startswith(message)


def test_a_400_digit_gain_is_one_line_naming_the_parameter():
    models = lifted_closed_loop(0.01, [1.0] * 3, [1.0] * 3, 8)
    cases = [
        (lambda: PType(HUGE), "p_type gp: an integer of 401 digits is too large for a float"),
        (lambda: PType([1.0, HUGE, 1.0]), "p_type gp[1]: an integer of 401 digits"),
        (lambda: NormOptimal(models, r=HUGE), "norm_optimal r: an integer of 401 digits"),
        (lambda: QFiltered(PType(1.0), cutoff_hz=HUGE), "Q-filter cutoff_hz: an integer"),
        (lambda: Forgetting(PType(1.0), rate=HUGE), "forgetting rate: an integer"),
        (lambda: AssistOptions(band=HUGE), "assist band (rad): an integer"),
        (lambda: SgnPDD2Options(sign_deadband=HUGE), "sign_deadband: an integer"),
        (lambda: StepSchedule((HUGE,), (1.0, 2.0)), "threshold 1: an integer"),
        (lambda: PDFeedback([1.0, HUGE], [1.0, 1.0]), "Kp[1]: an integer"),
        (lambda: NewtonILC(lambda trial: None, q=HUGE), "newton_ilc q: an integer"),
        (
            lambda: NewtonILC(lambda trial: None, inner_iterations=HUGE),
            "inner_iterations: an integer",
        ),
        (lambda: ConstrainedNormOptimal(PDFeedback([1.0], [1.0]), 0.01, 8, r=HUGE), "r: an"),
    ]
    for build, message in cases:
        with pytest.raises(ExoIlcInputError, match=re.escape(message)) as err:
            build()
        assert "\n" not in str(err.value) and len(str(err.value)) < 120


def test_as_number_and_as_gain():
    assert as_number("r", 1e-5, 0.0, open_lo=True) == 1e-5
    assert as_number("n", np.int64(3)) == 3.0 and isinstance(as_number("n", 3), float)
    np.testing.assert_array_equal(as_gain("gp", 2, 3), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(as_gain("gp", np.array([1, 2, 3]), 3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(as_gain("gp", [4.0], 3), [4.0, 4.0, 4.0])
    assert np.isnan(to_float(float("nan"), "value"))
    refused = [
        (lambda: as_number("q", float("nan")), "q: nan is not finite"),
        (lambda: as_number("q", -np.inf), "q: -inf is not finite"),
        (lambda: as_number("q", 0.0, 0.0, open_lo=True), r"q: 0.0 is outside \(0, inf\]"),
        (lambda: as_number("gamma", 2, 0, 2, open_hi=True), r"gamma: 2 is outside \[0, 2\)"),
        (lambda: as_number("q", "1"), "q: expected a number, got '1'"),
        (lambda: as_number("q", True), "q: expected a number, got True"),
        (lambda: as_number("q", None), "q: expected a number, got None"),
        (lambda: as_gain("kp", [1.0, np.nan, 1.0], 3), r"kp\[1\]: nan is not finite"),
        (lambda: as_gain("kp", -1.0, 3, lo=0.0), r"kp: -1.0 is outside \[0, inf\]"),
    ]
    for call, message in refused:
        with pytest.raises(ExoIlcInputError, match=message):
            call()
