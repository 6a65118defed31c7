"""Clinical movement measures (exo_ilc.report.movement) against analytic cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.report.movement import derivatives, ldlj, sparc, trial_measures


def min_jerk(duration: float, amplitude, dt: float = 1e-3):
    t = np.linspace(0.0, duration, round(duration / dt) + 1)
    tau = t / duration
    return t, np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, np.atleast_1d(amplitude))


@pytest.mark.parametrize("duration, amplitude", [(1.0, [1.0, 0.5]), (2.0, [0.3, -0.8, 1.2])])
def test_minimum_jerk_has_the_analytic_ldlj_and_the_papers_sparc(duration, amplitude):
    t, q = min_jerk(duration, amplitude)
    m = trial_measures(t, q)
    # integral of jerk^2 of a minimum-jerk reach: 720 A^2 / D^5; peak speed 1.875 A / D
    assert m["ldlj_amplitude"] == pytest.approx(-math.log(720.0), abs=1e-4)
    assert m["ldlj"] == pytest.approx(-math.log(720.0 / 1.875**2), abs=1e-4)
    assert m["sparc"] == pytest.approx(-1.4024, abs=2e-3)
    a = np.linalg.norm(amplitude)
    assert m["peak_speed"] == pytest.approx(1.875 * a / duration, rel=1e-9)
    np.testing.assert_allclose(m["range_of_motion"], np.abs(amplitude), rtol=1e-12)
    np.testing.assert_allclose(m["peak_joint_speed"], 1.875 * np.abs(amplitude) / duration)


def test_savitzky_golay_derivatives_of_a_quintic_are_exact():
    t, q = min_jerk(1.0, [1.0])
    _, qd, qdd, qddd = derivatives(t, q, window=0.05)
    tau = t
    np.testing.assert_allclose(qd[:, 0], 30 * tau**2 - 60 * tau**3 + 30 * tau**4, atol=1e-8)
    np.testing.assert_allclose(qddd[:, 0], 60 - 360 * tau + 360 * tau**2, atol=1e-5)


def test_two_submovements_are_less_smooth_than_one():
    t, one = min_jerk(2.0, [1.0])
    tau = np.clip(t / 1.2, 0, 1)
    first = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    tau = np.clip((t - 0.8) / 1.2, 0, 1)
    two = 0.5 * first + 0.5 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)  # two speed peaks
    smooth, jerky = trial_measures(t, one), trial_measures(t, two[:, None])
    assert jerky["sparc"] < smooth["sparc"] - 0.1
    assert jerky["ldlj"] < smooth["ldlj"] - 0.5
    assert jerky["ldlj_amplitude"] < smooth["ldlj_amplitude"] - 0.5


def test_encoder_noise_makes_a_movement_less_smooth():
    t, q = min_jerk(2.0, [1.0, 0.5, 0.3])
    noisy = q + np.random.default_rng(1).normal(0.0, 1e-3, q.shape)
    clean, rough = trial_measures(t, q), trial_measures(t, noisy)
    assert rough["ldlj"] < clean["ldlj"] - 1.0
    assert rough["sparc"] < clean["sparc"]


def test_no_movement_has_no_smoothness():
    with pytest.raises(ExoIlcInputError, match="zero throughout"):
        sparc(np.zeros(1000), 1e-3)
    t = np.linspace(0.0, 1.0, 101)
    m = trial_measures(t, np.zeros((101, 3)))
    assert m["sparc"] is None and m["ldlj"] is None and m["peak_speed"] == 0.0
    with pytest.raises(ExoIlcInputError, match="form"):
        ldlj(t, np.ones((101, 1)), np.ones((101, 1)), form="other")


def test_bad_input_is_refused_with_one_line():
    t = np.linspace(0.0, 1.0, 101)
    t[50] += 1e-4
    with pytest.raises(ExoIlcInputError, match="uniformly"):
        trial_measures(t, np.zeros((101, 3)))
    with pytest.raises(ExoIlcInputError, match="one row per sample"):
        trial_measures(np.linspace(0, 1, 101), np.zeros((100, 3)))
    with pytest.raises(ExoIlcInputError, match="window"):
        derivatives(np.linspace(0, 1, 101), np.zeros(101), window=-1.0)
