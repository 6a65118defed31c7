"""Baseline laws against updates computed by hand or by dense linear algebra."""

import numpy as np
import pytest
from scipy.linalg import toeplitz

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.laws import PDD2, NoLearning, PDType, PType, QFiltered
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.model_based import Gradient, InverseModel, NormOptimal
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.linearized import LinearizedPlant

T = np.arange(5) * 0.1
E = np.array([0.0, 1.0, -2.0, 3.0, 0.5])
ED = np.array([1.0, 0.0, 1.0, -1.0, 2.0])
EDD = np.array([0.5, -0.5, 0.0, 1.0, 1.0])
UFF = np.array([1.0, 1.0, 1.0, 1.0, 1.0])


def trial(n=1):
    z = np.zeros((5, n))
    col = lambda a: np.tile(a[:, None], (1, n))  # noqa: E731
    return TrialData(T, -col(E), -col(ED), -col(EDD), col(UFF) + 7, col(UFF), z, z, z)


def test_p_and_pd_and_pdd2_updates_by_hand():
    # e[k+1] updates u[k]; the last sample has no e[k+1]: it gets nothing.
    np.testing.assert_allclose(PType(2.0, n=1).update(trial()).u_ff[:, 0], [3, -3, 7, 2, 1])
    pd = PDType(2.0, 10.0, n=1).update(trial()).u_ff[:, 0]
    np.testing.assert_allclose(pd, [1 + 2 + 0, 1 - 4 + 10, 1 + 6 - 10, 1 + 1 + 20, 1])
    pdd2 = PDD2(2.0, 10.0, 4.0, n=1).update(trial()).u_ff[:, 0]
    np.testing.assert_allclose(pdd2, pd + 4.0 * EDD)  # edd at the same sample


def test_no_learning_keeps_zero_feedforward():
    assert np.all(NoLearning().update(trial(3)).u_ff == 0)


def test_q_filter_passes_dc_and_removes_nyquist():
    t = np.arange(2001) * 1e-3
    z = np.zeros((2001, 1))
    alt = (-1.0) ** np.arange(2001)
    data = TrialData(t, z, z, z, z, (0.3 + 0.1 * alt)[:, None], z, z, z)
    out = QFiltered(NoLearning(), cutoff_hz=5.0).update(data).u_ff
    assert np.all(out == 0)  # filtering zero gives zero
    law = QFiltered(PDType(0.0, 0.0, n=1), cutoff_hz=5.0)  # update = u_ff itself, filtered
    out = law.update(data).u_ff[:, 0]
    np.testing.assert_allclose(out[200:-200], 0.3, atol=2e-5)  # Nyquist gone, DC kept
    np.testing.assert_allclose(out, 0.3, atol=2e-3)  # Gustafsson edges: no big transient


@pytest.fixture(scope="module")
def small():
    ref = Reference.quintic([0.5, 0.3, 0.2], duration=0.4, dt=2e-3)
    fb = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
    models = lifted_closed_loop(ref.dt, fb.kp, fb.kv, len(ref.t))
    return ref, fb, models


def _trial_on_plant(ref, fb, u_ff):
    return LinearizedPlant(3).run_trial(u_ff, ref, fb).data


def test_norm_optimal_solves_the_normal_equations(small):
    ref, fb, models = small
    data = _trial_on_plant(ref, fb, np.zeros_like(ref.q))
    law = NormOptimal(models, q=2.0, r=1e-5)
    step = law.update(data).u_ff - data.u_ff
    for j, m in enumerate(models):
        P = toeplitz(m.h_q, np.zeros(m.N))  # dense reference, small N
        A = 2.0 * P.T @ P + 1e-5 * np.eye(m.N)
        np.testing.assert_allclose(
            step[:, j], np.linalg.solve(A, 2.0 * P.T @ data.e[:, j]), atol=1e-8
        )


def test_gradient_step_is_beta_PT_e(small):
    ref, fb, models = small
    data = _trial_on_plant(ref, fb, np.zeros_like(ref.q))
    law = Gradient(models, beta=[3.0, 4.0, 5.0])
    step = law.update(data).u_ff - data.u_ff
    for j, m in enumerate(models):
        P = toeplitz(m.h_q, np.zeros(m.N))
        np.testing.assert_allclose(step[:, j], [3.0, 4.0, 5.0][j] * P.T @ data.e[:, j], atol=1e-12)


def test_inverse_model_with_unit_gain_converges_in_one_trial(small):
    ref, fb, models = small
    first = _trial_on_plant(ref, fb, np.zeros_like(ref.q))
    second = _trial_on_plant(ref, fb, InverseModel(models, gamma=1.0).update(first).u_ff)
    assert np.abs(first.e).max() > 1e-3
    np.testing.assert_allclose(second.e, 0.0, atol=1e-9 * np.abs(first.e).max() * 1e3)


def test_model_based_laws_check_the_trial(small):
    ref, fb, models = small
    other = Reference.quintic([0.5, 0.3, 0.2], duration=0.5, dt=2e-3)
    data = _trial_on_plant(other, fb, np.zeros_like(other.q))
    with pytest.raises(ExoIlcInputError, match="lifted model is for 3 joints"):
        NormOptimal(models).update(data)
    with pytest.raises(ExoIlcInputError, match="gamma: 2.5 is outside \\(0, 2\\)"):
        InverseModel(models, gamma=2.5)
    with pytest.raises(ExoIlcInputError, match="cutoff_hz: -1 is outside"):
        QFiltered(NoLearning(), cutoff_hz=-1)
