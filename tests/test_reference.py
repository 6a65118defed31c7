"""References: the paper's quintics (eq. 17) and user-given motions."""

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference, time_grid

QF = [np.pi / 2, np.pi / 4, np.pi / 6]


def test_quintic_meets_eq_17_constraints():
    ref = Reference.quintic(QF, 5.0, 1e-3)
    assert ref.q.shape == (5001, 3)
    np.testing.assert_allclose(ref.q[0], 0, atol=1e-15)
    np.testing.assert_allclose(ref.q[-1], QF, rtol=1e-12)
    for d in (ref.qd, ref.qdd):
        np.testing.assert_allclose(d[[0, -1]], 0, atol=1e-12)
    # derivatives agree with finite differences of q
    np.testing.assert_allclose(np.gradient(ref.q, ref.t, axis=0)[1:-1], ref.qd[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(ref.qd, ref.t, axis=0)[1:-1], ref.qdd[1:-1], atol=1e-6)


def test_sampled_and_callable_references():
    t = time_grid(2.0, 1e-3)
    q = np.stack([np.sin(t), np.cos(2 * t), t**2], axis=1)
    ref = Reference.from_arrays(t, q)
    np.testing.assert_allclose(ref.qd[:, 0], np.cos(t), atol=1e-8)
    np.testing.assert_allclose(ref.qdd[:, 1], -4 * np.cos(2 * t), atol=1e-5)
    ref2 = Reference.from_callable(lambda t: (q, q * 0, q * 0), 2.0, 1e-3)
    np.testing.assert_array_equal(ref2.q, q)


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: time_grid(5.0, 0.3), "whole number"),
        (lambda: time_grid(-1.0, 0.1), "positive"),
        (lambda: Reference.from_arrays(np.arange(7.0), np.zeros((4, 3))), "shape"),
        (lambda: Reference.from_arrays([0, 1, 2, 3, 4, 5, 7], np.zeros((7, 3))), "uniform"),
        (lambda: Reference.from_arrays(np.arange(7.0), np.full((7, 3), np.nan)), "NaN"),
        (lambda: Reference.quintic([1, 2], q_initial=[0, 0, 0]), "same length"),
    ],
)
def test_bad_references(call, match):
    with pytest.raises(ExoIlcInputError, match=match):
        call()


def test_from_file_reads_every_csv_form_onto_one_uniform_grid(tmp_path):
    from exo_ilc.io import csv_bytes

    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 0.5, 1e-2)
    body = csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t + 2.0, ref.q]))
    forms = {
        "header.csv": body,
        "headerless.csv": body.split(b"\n", 1)[1],
        "spreadsheet.csv": b"\xef\xbb\xbf" + body.replace(b"\n", b"\r\n") + b"\r\n# end\r\n",
    }
    for name, raw in forms.items():
        (tmp_path / name).write_bytes(raw)
        got = Reference.from_file(tmp_path / name)
        np.testing.assert_allclose(got.t, ref.t, rtol=0, atol=1e-12)  # shifted to start at 0
        np.testing.assert_array_equal(got.q, ref.q)
        assert got.name == name[:-4]
    assert Reference.from_file(tmp_path / "header.csv", dt=5e-3).t.size == 101
    with pytest.raises(ExoIlcInputError, match="run.dt: T = 0.5 s at dt = 1e-09 s"):
        Reference.from_file(tmp_path / "header.csv", dt=1e-9, dt_option="run.dt")
