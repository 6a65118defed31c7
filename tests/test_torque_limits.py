"""Limit geometry: the projection of a feedforward onto the torque limits and a change bound
(against a brute-force search in torque coordinates), and the count of samples over a limit."""

import numpy as np
import pytest

from exo_ilc.control.torque_limits import (
    TorqueMap,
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
