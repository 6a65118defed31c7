"""The learning loop's per-trial records, against NumPy's reductions on the kept trials."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.sim.learning import _records, run_learning
from exo_ilc.sim.linearized import LinearizedPlant


def _numpy(e, u, u_ff, u_next):
    return (
        np.abs(e).max(axis=0),
        np.sqrt(np.mean(e**2, axis=0)),
        np.abs(u).max(axis=0),
        np.abs(u_ff).max(axis=0),
        bool(np.all(np.isfinite(u_next))),
    )


def test_one_pass_records_equal_the_numpy_reductions():
    rng = np.random.default_rng(3)
    e, u, u_ff, u_next = (rng.normal(scale=s, size=(501, 3)) for s in (1e-3, 5.0, 2.0, 2.0))
    got, want = _records(e, u, u_ff, u_next), _numpy(e, u, u_ff, u_next)
    for g, w in zip(got[:4], want[:4], strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=0)
    assert got[4] is True


@pytest.mark.parametrize("where", [0, 1, 2, 3])
def test_a_non_finite_value_keeps_numpys_semantics(where):
    rng = np.random.default_rng(4)
    arrays = [rng.normal(size=(50, 3)) for _ in range(4)]
    arrays[where][17, 1] = np.nan
    got, want = _records(*arrays), _numpy(*arrays)
    for g, w in zip(got[:4], want[:4], strict=True):
        np.testing.assert_array_equal(g, w)  # NaN where NumPy has NaN
    assert got[4] is (where != 3)


def test_run_records_match_the_kept_trials():
    scenario = load_scenario(None)
    ref = scenario.reference()
    plant = LinearizedPlant(3, scenario.disturbance())
    run = run_learning(plant, scenario.paper_law(), scenario.feedback(), ref, 4, keep=range(1, 5))
    for k, data in run.trials.items():
        e = data.q_ref - data.q
        np.testing.assert_allclose(run.records["max_abs_error"][k - 1], np.abs(e).max(axis=0))
        np.testing.assert_allclose(
            run.records["rms_error"][k - 1], np.sqrt(np.mean(e**2, axis=0)), rtol=1e-12
        )
        np.testing.assert_allclose(run.records["peak_abs_input"][k - 1], np.abs(data.u).max(0))
        np.testing.assert_allclose(
            run.records["peak_abs_feedforward"][k - 1], np.abs(data.u_ff).max(axis=0)
        )


def test_the_progress_bar_says_the_first_trial_may_compile(capsys):
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import setup_run

    s = load_scenario().overridden({"run": {"duration": 0.5, "dt": 0.005}}, "test")
    setup_run(s, "nonlinear").run(2, progress="nonlinear plant")
    assert "trial 1 compiles the numba kernels unless cached" in capsys.readouterr().err
