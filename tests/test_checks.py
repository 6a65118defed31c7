"""The one validator (exo_ilc.checks) and the law parameters checked through it."""

from __future__ import annotations

import pytest

from exo_ilc.checks import check_names, check_number, merge
from exo_ilc.control.registry import check_params
from exo_ilc.errors import ExoIlcInputError


def test_a_number_beyond_the_floats_range_is_one_line_not_an_overflow():
    with pytest.raises(
        ExoIlcInputError, match="law.params.gp: an integer of 401 digits is too large"
    ):
        check_number(10**400, "law.params.gp", 0.0, 1e6)


def test_a_400_digit_gain_is_refused_by_the_law_parameters():
    with pytest.raises(ExoIlcInputError, match="law.params.gp"):
        check_params("pd_type", {"gp": 10**400}, 3)
    with pytest.raises(ExoIlcInputError, match=r"law.params.gp: an integer of 401 digits"):
        check_params("pd_type", {"gp": [1.0, 2.0, -(10**400)]}, 3)


@pytest.mark.parametrize("value", [True, "1", None, float("nan"), float("inf")])
def test_what_is_not_a_finite_number_is_refused(value):
    with pytest.raises(ExoIlcInputError, match="^x: "):
        check_number(value, "x")


def test_integers_only_where_asked_and_open_ranges_exclude_their_end():
    assert check_number(3, "k", 1, 5, integer=True) == 3
    with pytest.raises(ExoIlcInputError, match="expected an integer"):
        check_number(3.0, "k", 1, 5, integer=True)
    with pytest.raises(ExoIlcInputError, match=r"outside \(0, 1\]"):
        check_number(0.0, "dt", 0.0, 1.0, open_lo=True)


def test_names_are_known_and_never_repeated():
    assert check_names(["b", "a"], ["a", "b"], "law") == ("b", "a")
    with pytest.raises(ExoIlcInputError, match="law 'a' is named twice"):
        check_names(["a", "a"], ["a", "b"], "law")
    with pytest.raises(ExoIlcInputError, match="unknown scenario 'c'"):
        check_names(["c"], ["a", "b"], "scenario")
    with pytest.raises(ExoIlcInputError, match="no law named"):
        check_names([], ["a"], "law")


def test_merge_copies_and_leaves_its_inputs_alone():
    base = {"run": {"keep": [1, 2]}, "law": {"type": "p"}}
    override = {"run": {"keep": [3]}}
    out = merge(base, override)
    out["run"]["keep"].append(4)
    assert base == {"run": {"keep": [1, 2]}, "law": {"type": "p"}}
    assert override == {"run": {"keep": [3]}}
