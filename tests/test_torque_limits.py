"""Limit geometry: the projections onto the torque limits (by hand, by their KKT conditions,
and with a change bound against a search in torque coordinates), conditional integration in
torque coordinates, and the count of samples over a limit."""

import numpy as np
import pytest

from exo_ilc.control.torque_limits import (
    TorqueMap,
    hold_saturated_torques,
    project_feedforward,
    project_to_torque_limits,
    torque_excess,
)
from exo_ilc.errors import ExoIlcInputError


def _map(seed=0, N=40, n=3):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(N, n, n))
    A = M @ np.swapaxes(M, 1, 2) + np.eye(n)
    return TorqueMap(A, rng.normal(size=(N, n)), [2.0, 1.5, 1.0]), rng


def test_the_projection_is_the_nearest_point_of_both_boxes():
    tmap, rng = _map()
    u = rng.normal(size=(40, 3)) * 3
    prev = project_to_torque_limits(rng.normal(size=(40, 3)), tmap)  # feasible
    bound = np.array([0.3, 0.2, 0.1])
    out = project_feedforward(u, tmap, prev, bound, rtol=0.0)
    t, t0, tp = tmap.torque(out), tmap.torque(u), tmap.torque(prev)
    assert np.all(np.abs(t) <= tmap.limit + 1e-12)
    assert np.all(np.abs(t - tp) <= bound + 1e-12)
    # nearest in the torque metric: no feasible torque on a grid of the box is closer
    lo = np.maximum(-tmap.limit, tp - bound)
    hi = np.minimum(tmap.limit, tp + bound)
    for _ in range(300):
        s = lo + rng.uniform(size=lo.shape) * (hi - lo)
        assert np.all(((s - t0) ** 2).sum(axis=1) >= ((t - t0) ** 2).sum(axis=1) - 1e-12)


def test_without_a_previous_feedforward_it_is_the_plain_projection():
    tmap, rng = _map(1)
    u = rng.normal(size=(40, 3)) * 3
    np.testing.assert_array_equal(
        project_feedforward(u, tmap, rtol=0.0), project_to_torque_limits(u, tmap)
    )
    np.testing.assert_array_equal(project_feedforward(u, tmap, None, 0.1, 0.0), project_to_torque_limits(u, tmap))  # fmt: skip
    inside = project_feedforward(u, tmap)  # the default keeps 1e-9 of room
    assert np.all(np.abs(tmap.torque(inside)) < tmap.limit)  # within, with 1e-9 of room
    assert np.all(np.abs(tmap.torque(inside)) <= (1 - 1e-9) * tmap.limit + 1e-12)


def test_limits_that_fell_win_over_the_change_bound():
    A = np.ones((1, 1, 1))
    tmap = TorqueMap(A, np.zeros((1, 1)), [1.0])
    # last feedforward at 3 N m, limit now 1 N m, change bound 0.5: the limit wins
    out = project_feedforward(np.array([[3.0]]), tmap, np.array([[3.0]]), 0.5, rtol=0.0)
    assert out[0, 0] == 1.0


def test_torque_excess_counts_and_measures():
    tau = np.array([[1.0, -3.0], [2.5, 0.0], [np.nan, 0.5]])
    samples, worst = torque_excess(tau, [2.0, np.inf])
    assert samples.tolist() == [2, 0]
    assert worst[0] == np.inf and worst[1] == 0.0
    samples, worst = torque_excess(tau[:2], [2.0, 1.0])
    assert samples.tolist() == [1, 1] and worst.tolist() == [0.5, 2.0]


def test_a_map_with_non_finite_entries_is_refused():
    A = np.ones((2, 1, 1))
    with pytest.raises(ExoIlcInputError, match="A and c must be finite"):
        TorqueMap(A, np.array([[np.nan], [0.0]]), [1.0])


def test_projection_by_hand_and_kkt():
    # one joint: A = 2, c = 1, limit 3; a = 2 gives tau = 5 -> clipped to 3 -> b = 1
    tm = TorqueMap(np.full((1, 1, 1), 2.0), np.ones((1, 1)), [3.0])
    assert project_to_torque_limits(np.array([[2.0]]), tm)[0, 0] == pytest.approx(1.0)
    assert project_to_torque_limits(np.array([[0.5]]), tm)[0, 0] == pytest.approx(0.5)
    # several joints: feasible, and no feasible point is nearer in the torque metric;
    # KKT: the torque change is -(multiplier) on the active side only
    tmap, rng = _map(3)
    a = rng.normal(size=(40, 3)) * 3
    b = project_to_torque_limits(a, tmap)
    tb, ta = tmap.torque(b), tmap.torque(a)
    assert np.all(np.abs(tb) <= tmap.limit + 1e-12)
    lam = ta - tb  # = multiplier of |tau| <= limit in the torque metric
    active = np.isclose(np.abs(tb), tmap.limit)
    assert np.all(np.abs(lam[~active]) < 1e-12)
    assert np.all(lam[active] * np.sign(tb[active]) >= -1e-12)  # pushes outward only
    rng = np.random.default_rng(1)
    for _ in range(200):
        t = rng.uniform(-1, 1, tb.shape) * tmap.limit
        assert (((t - ta) ** 2).sum(axis=1) >= ((tb - ta) ** 2).sum(axis=1) - 1e-12).all()


def test_hold_saturated_torques_is_the_projection_onto_the_unwinding_half_spaces():
    # Independent check: per sample, the result is feasible (no clipped joint's torque is
    # pushed further), and no feasible step is nearer in the torque metric (random feasible
    # points), and unclipped samples are untouched.
    rng = np.random.default_rng(7)
    N, n = 40, 3
    M = rng.normal(size=(N, n, n))
    A = M @ np.swapaxes(M, 1, 2) + 0.1 * np.eye(n)
    step = rng.normal(size=(N, n))
    sat = rng.random((N, n)) < 0.4
    sat[:5] = False
    sign = np.where(rng.random((N, n)) < 0.5, -1.0, 1.0)
    out = hold_saturated_torques(step, A, sat, sign)
    np.testing.assert_array_equal(out[:5], step[:5])
    d_out = np.einsum("kij,kj->ki", A, out)
    d_in = np.einsum("kij,kj->ki", A, step)
    assert np.all((d_out * sign)[sat] <= 1e-12)  # nothing asks a clipped actuator for more
    np.testing.assert_allclose(d_out[~sat], d_in[~sat], atol=1e-10)  # the rest is kept
    pushing = sat & (d_in * sign > 0)
    assert pushing.sum() > 10 and (sat & ~pushing).sum() > 10  # both cases occur
    np.testing.assert_allclose(d_out[sat & ~pushing], d_in[sat & ~pushing], atol=1e-10)
    for _ in range(200):  # feasible candidates are never nearer in the torque metric
        cand = d_in + rng.normal(size=(N, n))
        cand[sat & (cand * sign > 0)] *= -1
        assert np.all(((cand - d_in) ** 2).sum(1) >= ((d_out - d_in) ** 2).sum(1) - 1e-12)
