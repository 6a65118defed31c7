"""exo_ilc.config.scenario: the paper's scenario as data, overrides, validation messages."""

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.errors import ExoIlcInputError


def test_shipped_scenario_holds_the_papers_numbers():
    s = load_scenario()
    c = s.config
    assert c["run"]["iterations"] == 100 and c["run"]["duration"] == 5.0
    assert c["feedback"]["kp"] == [10.0, 25.0, 2.0] and c["feedback"]["kv"] == [4.6, 15.0, 6.0]
    law = s.paper_law()
    assert law.M[0].values == (0.001, 0.005, 0.09)
    assert law.M1[0].thresholds == (0.1, 0.2, 0.5)
    eta = s.disturbance()(np.array([0.0, 2.0]))
    np.testing.assert_allclose(eta[:, 0], 0.1 * np.exp(1 - np.array([0.0, 2.0])))
    np.testing.assert_allclose(eta[:, 1], 10 - 0.2 * np.array([0.0, 8.0]))
    np.testing.assert_allclose(eta[:, 2], 0.2 * np.sin(np.pi * np.array([0.0, 2.0])), atol=1e-15)
    ref = s.reference()
    np.testing.assert_allclose(ref.q[-1], [np.pi / 2, np.pi / 4, np.pi / 6])
    assert s.arm_parameters().masses == pytest.approx((0, 1.4, 1.1))


def test_override_key_by_key(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[run]\niterations = 7\n[law]\nbase = "feedforward"\n')
    s = load_scenario(p)
    assert s.iterations == 7 and s.paper_law().options.base == "feedforward"
    assert s.config["run"]["dt"] == 0.001  # untouched keys keep the paper's values


@pytest.mark.parametrize(
    "text,match",
    [
        ("[run]\niteratons = 7\n", "unknown key 'run.iteratons'"),
        ("[runs]\n", "unknown key 'runs'"),
        ('[run]\niterations = "many"\n', "run.iterations: expected a number"),
        ("[run]\niterations = 2.5\n", "run.iterations: expected an integer"),
        ("[run]\ndt = -0.001\n", r"run.dt: -0.001 is outside"),
        ("[run]\ndt = 0.003\n", "not a whole number"),
        ("[feedback]\nkp = [1.0, 2.0]\n", r"feedback.kp: expected 3 entries"),
        ('[law]\nhole = "middle"\n', "law.hole: 'middle' is not one of"),
        ("[law.M]\nthresholds = [0.5, 0.1]\n", "law.M: thresholds must be"),
        ('[disturbance]\njoint2 = [{ type = "cos" }]\n', r"disturbance.joint2\[0\].type"),
        ('[run]\nplants = ["linear"]\n', "run.plants: 'linear' is not one of"),
        ("[run\n", "not valid TOML"),
    ],
)
def test_bad_scenario_files_name_the_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ExoIlcInputError, match=match) as info:
        load_scenario(p)
    assert str(p) in str(info.value)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ExoIlcInputError, match="not found"):
        load_scenario(tmp_path / "none.toml")


def test_reference_from_csv(tmp_path):
    t = np.linspace(0, 5, 501)
    q = np.stack([0.5 * np.sin(np.pi * t / 5) ** 2] * 3, axis=1)
    np.savetxt(tmp_path / "reach.csv", np.column_stack([t, q]), delimiter=",", header="t,q1,q2,q3")
    (tmp_path / "s.toml").write_text('[reference]\ntype = "file"\nfile = "reach.csv"\n')
    ref = load_scenario(tmp_path / "s.toml").reference()
    assert ref.dt == pytest.approx(1e-3) and ref.q.shape == (5001, 3)
    np.testing.assert_allclose(ref.q[::10], q, atol=1e-6)


@pytest.mark.parametrize(
    "text,match",
    [
        (
            '[law]\ntype = "pd_type"\nbase = "feedforward"\n',
            "law.base: read by the paper's law only, and law.type is 'pd_type'",
        ),
        (
            '[law]\ntype = "norm_optimal"\n[law.M]\nthresholds = [0.1]\nvalues = [1.0, 2.0]\n',
            "law.M: read by the paper's law only",
        ),
        (
            "[run]\niterations = 3\nkeep_iterations = [1, 999]\n",
            "run.keep_iterations: 999 is beyond run.iterations = 3",
        ),
        (
            '[law]\ntype = "pd_type"\nparams = { gp = ' + "9" * 400 + " }\n",
            "law.params.gp: an integer of 400 digits is too large for a float",
        ),
        ("[run]\nseed = " + "9" * 400 + "\n", "run.seed: an integer of 400 digits is too large"),
    ],
)
def test_keys_the_run_would_ignore_or_cannot_hold_are_refused(tmp_path, text, match):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ExoIlcInputError, match=match):
        load_scenario(p)


def test_the_paper_laws_options_stay_allowed_with_the_paper_law(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[law]\ntype = "sgn_pdd2_open_loop"\nbase = "feedforward"\n')
    assert load_scenario(p).paper_law().options.base == "feedforward"


_ALIAS = """[law]
hole = "upper"
sign_deadband = 1e-8
[law.M1]
thresholds = [0.1, 0.3]
values = [0.02, nan, 0.08]
"""
_PARAMS = """[law.params]
hole = "upper"
sign_deadband = 1e-8
[law.params.M1]
thresholds = [0.1, 0.3]
values = [0.02, nan, 0.08]
"""


def test_the_paper_laws_keys_and_its_params_are_the_same_law(tmp_path):
    (tmp_path / "alias.toml").write_text(_ALIAS)
    (tmp_path / "params.toml").write_text(_PARAMS)
    alias = load_scenario(tmp_path / "alias.toml").paper_law()
    params = load_scenario(tmp_path / "params.toml").paper_law()
    assert alias.describe() == params.describe()
    # the hole between 0.1 and 0.3 filled from the band above; M and M2 the paper's
    assert alias.M1[0].values == (0.02, 0.08, 0.08) and alias.options.sign_deadband == 1e-8
    assert alias.M[0].values == (0.001, 0.005, 0.09) and alias.M2[0].thresholds == (0.5, 1.0)


def test_a_partial_schedule_table_keeps_the_papers_other_key(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[law.params.M]\nvalues = [0.002, 0.004, 0.08]\n")
    law = load_scenario(p).paper_law()
    assert law.M[0].thresholds == (0.1, 0.5) and law.M[0].values == (0.002, 0.004, 0.08)


@pytest.mark.parametrize(
    "text,match",
    [
        (
            '[law]\nhole = "upper"\nparams = { hole = "lower" }\n',
            r"law.params.hole: also given as law.hole",
        ),
        ('[law]\nparams = { hole = "middle" }\n', r"law.params.hole: 'middle' is not one of"),
        (
            "[law.params.M]\nthresholds = [0.1]\n",
            r"law.params.M: a step schedule with 1 thresholds needs 2 values, got 3",
        ),
        ("[law.params.M]\nvalues = [0.1, -1.0, 0.2]\n", r"law.params.M.values\[1\]: -1.0 is"),
        ("[law]\nparams = { M = 3.0 }\n", r"law.params.M: expected a table of thresholds"),
        ("[law]\nparams = { sign_deadband = 2.0 }\n", r"law.params.sign_deadband: 2.0 is outside"),
    ],
)
def test_bad_paper_law_params_name_the_file_and_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ExoIlcInputError, match=match) as info:
        load_scenario(p)
    assert str(info.value).startswith(f"{p}: ") and "\n" not in str(info.value)
