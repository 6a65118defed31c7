"""exo_ilc.savgol gives SciPy's Savitzky-Golay numbers without importing scipy.signal."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import savgol_filter as scipy_savgol

from exo_ilc.savgol import savgol_filter
from tests.support.sessions import env


@pytest.mark.parametrize("window, order", [(3, 2), (5, 0), (21, 4), (101, 4), (7, 6)])
@pytest.mark.parametrize("shape", [(101,), (300, 3), (3001, 1)])
def test_smoothing_is_scipys_bit_for_bit(window, order, shape):
    rng = np.random.default_rng(window * 10 + order)
    t = np.linspace(0, 3, shape[0])
    x = np.sin(2 * t).reshape(-1, *[1] * (len(shape) - 1)) + 1e-3 * rng.standard_normal(shape)
    expected = scipy_savgol(x, window, order, axis=0, mode="interp")
    got = savgol_filter(x, window, order)
    assert got.shape == expected.shape
    assert np.array_equal(got, expected)  # not close: the same floats


def test_a_window_as_long_as_the_signal_fits_one_polynomial():
    x = np.arange(5.0) ** 2
    assert np.array_equal(savgol_filter(x, 5, 2), scipy_savgol(x, 5, 2, mode="interp"))
    np.testing.assert_allclose(savgol_filter(x, 5, 2), x, atol=1e-12)


@pytest.mark.parametrize("window, order", [(4, 2), (5, 5), (7, 2)])
def test_an_even_window_an_order_too_high_or_a_window_past_the_signal_is_refused(window, order):
    with pytest.raises(ValueError):
        savgol_filter(np.zeros(6), window, order)


def test_importing_and_smoothing_leave_scipy_signal_unloaded():
    code = (
        "import sys, numpy as np; from exo_ilc.savgol import savgol_filter; "
        "savgol_filter(np.ones((50, 2)), 21, 4); print('scipy.signal' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env(), capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
