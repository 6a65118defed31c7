"""Lifted form: the convolution model against the plant, and predictions against simulation."""

import numpy as np
import pytest

from exo_ilc.control.analysis import analyze, predict_errors
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.laws import PDD2, PDType, PType, QFiltered
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.model_based import Gradient, InverseModel, NormOptimal
from exo_ilc.disturbance import PAPER_DISTURBANCE
from exo_ilc.reference import Reference
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.linearized import LinearizedPlant

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
REF = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 2.0, 1e-3)
MODELS = lifted_closed_loop(REF.dt, FB.kp, FB.kv, len(REF.t))
PLANT = LinearizedPlant(3, PAPER_DISTURBANCE)


def test_lifted_model_reproduces_the_plant():
    rng = np.random.default_rng(3)
    u = rng.normal(size=REF.q.shape)
    free = PLANT.run_trial(np.zeros_like(u), REF, FB).data
    forced = PLANT.run_trial(u, REF, FB).data
    for j, m in enumerate(MODELS):
        assert m.h_q[0] == 0 and m.h_v[0] == 0  # strictly causal
        np.testing.assert_allclose(forced.q[:, j], free.q[:, j] + m.P(u[:, j]), atol=1e-11)
        np.testing.assert_allclose(forced.qd[:, j], free.qd[:, j] + m.Pv(u[:, j]), atol=1e-10)
    # the transpose is the adjoint: <P x, y> = <x, P^T y>
    x, y = rng.normal(size=m.N), rng.normal(size=m.N)
    assert np.dot(m.P(x), y) == pytest.approx(np.dot(x, m.PT(y)), rel=1e-10)


LAWS = {
    "p": PType(FB.kp),
    "pd": PDType(FB.kp, FB.kv),
    "pdd2": PDD2(FB.kp, FB.kv, 0.5, feedback=FB),
    "norm_optimal": NormOptimal(MODELS, 1.0, 1e-10),
    "gradient": Gradient(MODELS),
    "inverse": InverseModel(MODELS, 0.7),
}


@pytest.mark.parametrize("name", list(LAWS))
def test_predicted_errors_match_simulation(name):
    law = LAWS[name]
    K = 8
    run = run_learning(PLANT, law, FB, REF, K, keep=[1, 2])
    predicted = predict_errors(law, MODELS, run.trials[1], run.trials[2].u_ff, K, REF.dt)
    simulated = run.records["max_abs_error"]
    scale = simulated[0]
    assert np.all(np.abs(predicted - simulated) <= 1e-6 * scale + 1e-3 * simulated)


def test_analysis_figures():
    pdd2 = analyze(LAWS["pdd2"], MODELS, REF.dt)
    for j, a in enumerate(pdd2):
        m = MODELS[j]
        diag = 1 - FB.kp[j] * m.h_q[1] - FB.kv[j] * m.h_v[1] - 0.5
        assert a.rho == pytest.approx(abs(diag)) and a.method.startswith("diagonal")
        assert a.asymptotic and a.monotonic
    p = analyze(LAWS["p"], MODELS, REF.dt)
    assert all(a.asymptotic for a in p) and not any(a.monotonic for a in p)
    inv = analyze(LAWS["inverse"], MODELS, REF.dt)
    assert all(a.rho == pytest.approx(0.3) for a in inv)
    q = analyze(QFiltered(PDType(FB.kp, FB.kv), 5.0), MODELS, REF.dt)
    assert all(a.norm < 1 for a in q)
    # Norm-optimal and gradient ILC: symmetric M, convergent and monotone on every finite
    # trial (sup of the symbol = 1 is the N -> infinity limit only).
    for name in ("norm_optimal", "gradient"):
        for a in analyze(LAWS[name], MODELS, REF.dt):
            assert a.asymptotic and a.monotonic and 0 < a.gap < 1e-6, (name, a)
            assert a.norm_limit == pytest.approx(1.0, abs=1e-9)


SMALL = lifted_closed_loop(1e-3, FB.kp, FB.kv, 301)


def _dense_M(law, j, model):
    M, n1 = law.shifted_step(j, model, dt=1e-3)
    return np.column_stack([M(e) for e in np.eye(n1)])


def test_lanczos_gram_extremes_match_a_dense_svd():
    for m in SMALL:
        s_min, s_max = m.shifted_gram_extremes()
        sv = np.linalg.svd(m.dense()[1:, :-1], compute_uv=False)
        assert s_max == pytest.approx(sv.max() ** 2, rel=1e-8)
        assert s_min == pytest.approx(sv.min() ** 2, rel=1e-6)


@pytest.mark.parametrize(
    "name", ["norm_optimal", "gradient", "gradient_too_long", "pdd2", "inverse"]
)
def test_finite_trial_spectrum_matches_the_dense_M(name):
    """The analysis' rho and ||M||_2 against eigenvalues and singular values of the dense M
    (N = 301): this failed when norm-optimal and gradient ILC were labelled from their
    symbol alone ("asymptotic: no, monotonic: no")."""
    model_laws = {
        "norm_optimal": NormOptimal(SMALL, 1.0, 1e-9),
        "gradient": Gradient(SMALL, beta=[1.8 / m.shifted_gram_extremes()[1] for m in SMALL]),
        # a step beyond 2 / sigma_max^2: the top eigenvalue 1 - beta s_max < -1 diverges
        "gradient_too_long": Gradient(
            SMALL, beta=[2.5 / m.shifted_gram_extremes()[1] for m in SMALL]
        ),
        "pdd2": LAWS["pdd2"],
        "inverse": InverseModel(SMALL, 0.7),
    }
    law = model_laws[name]
    for j, (a, m) in enumerate(zip(analyze(law, SMALL, 1e-3), SMALL, strict=True)):
        dense = _dense_M(law, j, m)
        if name == "pdd2":  # triangular Toeplitz: eigvals of the non-normal dense M are
            assert np.abs(np.triu(dense, 1)).max() < 1e-12  # ill-conditioned; read the
            rho = np.abs(np.diag(dense)).max()  # diagonal of the (exactly) triangular M
        else:
            rho = np.abs(np.linalg.eigvals(dense)).max()
        norm = np.linalg.norm(dense, 2)
        assert a.rho == pytest.approx(rho, rel=1e-9, abs=1e-9)
        if 1 - rho > 1e-9:  # resolved in double precision by the dense matrix
            assert a.asymptotic == (rho < 1)
        if name == "gradient_too_long":
            assert not a.asymptotic and not a.monotonic and a.rho == pytest.approx(1.5)
        if name in (
            "norm_optimal",
            "gradient",
            "gradient_too_long",
            "inverse",
        ):  # the finite-trial norm itself
            assert a.norm == pytest.approx(norm, rel=1e-9, abs=1e-9)
            assert a.monotonic == (norm < 1)
        else:  # a bound, valid for every N
            assert norm <= a.norm * (1 + 1e-12)
    if name == "norm_optimal":
        # 1 - rho is resolved, not rounded away: q s_min / (q s_min + r), s_min from a dense SVD
        s_min = np.linalg.svd(SMALL[0].dense()[1:, :-1], compute_uv=False).min() ** 2
        gap = s_min / (s_min + 1e-9)
        assert analyze(law, SMALL[:1], 1e-3)[0].gap == pytest.approx(gap, rel=1e-6)
