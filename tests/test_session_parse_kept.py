"""An added trial's parse and the reference's are kept in DIR/cache, their numbers the files'."""

from __future__ import annotations

import json
import shutil

import numpy as np

from exo_ilc.io import read_csv_table, read_trial_csv
from exo_ilc.session.formats import reference_columns
from exo_ilc.session.parsed import CACHE
from exo_ilc.session.session import Session
from tests.support.sessions import make_session, synthetic_trial


def _copies(root) -> set:
    folder = root / CACHE
    return set(folder.iterdir()) if folder.is_dir() else set()


def _numbers(copy):
    """A copy's numbers, read by hand: a JSON header line, then little-endian float64."""
    head, _, body = copy.read_bytes().partition(b"\n")
    return np.frombuffer(body, "<f8").reshape(json.loads(head)["shape"])


def test_an_added_trial_is_stored_with_its_parse_the_numbers_of_the_stored_file(tmp_path):
    s = make_session(tmp_path / "S", law="norm_optimal")
    shutil.rmtree(s.root / CACHE, ignore_errors=True)
    before = _copies(s.root)
    result = s.add(synthetic_trial(s, tmp_path / "t.csv", extra=("qd", "tau")))
    stored = s.root / "trials" / f"{result.record['sha256']}.csv"
    by_hand = read_trial_csv(stored)
    kept = [p for p in _copies(s.root) - before if p.name.endswith(".f8")]
    assert any(np.array_equal(_numbers(p), by_hand.data) for p in kept)
    trials = Session.open(s.root).trials()  # a new process: the same numbers
    assert np.array_equal(trials[0].q, by_hand.data[:, [1, 2, 3]])


def test_the_reference_read_from_its_copy_is_the_files_numbers_bit_for_bit(tmp_path):
    s = make_session(tmp_path / "S", law="norm_optimal")
    shutil.rmtree(s.root / CACHE, ignore_errors=True)
    first = Session.open(s.root).reference  # parses, keeps the copy
    assert len(_copies(s.root)) == 1
    again = Session.open(s.root).reference  # from the copy
    table = read_csv_table(s.root / "reference.csv", reference_columns(3))
    for ref in (first, again):
        assert np.array_equal(ref.t, table.column("t"))
        assert np.array_equal(ref.q, table.data[:, 1:4])
        assert np.array_equal(ref.qdd, table.data[:, 7:10])
