"""Step-function schedules of eq. (21): bands, boundaries, holes."""

import math

import numpy as np
import pytest

from exo_ilc.control.schedules import StepSchedule
from exo_ilc.errors import ExoIlcInputError

M = StepSchedule((0.1, 0.5), (0.001, 0.005, 0.09))
M1 = StepSchedule((0.1, 0.2, 0.5), (0.01, 0.05, math.nan, 0.09))


def test_bands_of_the_papers_M_table():
    x = np.array([0.0, 0.05, 0.0999, 0.2, 0.4999, 0.7, 10.0])
    assert M(x).tolist() == [0.001, 0.001, 0.001, 0.005, 0.005, 0.09, 0.09]


def test_boundary_rule_decides_equal_arguments():
    at = np.array([0.1, 0.5])
    assert M(at).tolist() == [0.005, 0.09]  # ">=" in the upper rows
    assert M.with_boundary("lower")(at).tolist() == [0.001, 0.005]


def test_hole_of_M_prime_is_refused_until_filled():
    with pytest.raises(ExoIlcInputError, match="band without a value"):
        M1(np.array([0.3]))
    assert M1(np.array([0.15])).tolist() == [0.05]  # outside the hole it works
    x = np.array([0.05, 0.15, 0.3, 0.6])
    assert M1.filled("lower")(x).tolist() == [0.01, 0.05, 0.05, 0.09]
    assert M1.filled("upper")(x).tolist() == [0.01, 0.05, 0.09, 0.09]


def test_hole_at_an_edge_takes_the_only_neighbour():
    s = StepSchedule((1.0,), (math.nan, 2.0))
    assert s.filled("lower")(np.array([0.5])).tolist() == [2.0]


@pytest.mark.parametrize(
    "th,vals,match",
    [
        ((0.5, 0.1), (1, 2, 3), "ascending"),
        ((0.1,), (1, 2, 3), "needs 2 values"),
        ((0.1,), (-1, 2), ">= 0"),
        ((-0.1,), (1, 2), "ascending"),
        ((0.1,), (math.nan, math.nan), "at least one value"),
    ],
)
def test_bad_tables(th, vals, match):
    with pytest.raises(ExoIlcInputError, match=match):
        StepSchedule(th, vals)
