"""A session keeps the parse of its stored tables in DIR/cache; the numbers stay the file's."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from exo_ilc.io import read_csv_table, read_trial_csv
from exo_ilc.session.formats import feedforward_columns, read_feedforward
from exo_ilc.session.parsed import CACHE
from exo_ilc.session.parsed import read_trial_csv as cached_read_trial
from exo_ilc.session.session import Session
from tests.support.sessions import make_session, synthetic_trial


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    work = tmp_path_factory.mktemp("parsed")
    s = make_session(work / "S", law="norm_optimal")
    for k in range(2):
        s.add(synthetic_trial(s, work / f"t{k}.csv", seed=k, extra=("qd", "qdd", "tau")))
    shutil.rmtree(work / "S" / CACHE, ignore_errors=True)
    return work / "S"


def _copy(stored, tmp_path) -> Session:
    shutil.copytree(stored, tmp_path / "S")
    return Session.open(tmp_path / "S")


def _parsed_by_hand(root):
    """Every stored trial and feedforward as the plain readers give them (no cache)."""
    trials = [read_trial_csv(p).data for p in sorted((root / "trials").glob("*.csv"))]
    ffs = [
        read_csv_table(p, feedforward_columns(3)).data
        for p in sorted((root / "feedforward").glob("*.csv"))
    ]
    return trials, ffs


def _numbers(trials) -> list:
    return [np.column_stack([t.q, t.qd, t.qdd, t.tau, t.u_ff]) for t in trials]


def _same(a, b) -> bool:
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_the_trials_read_from_the_copies_are_the_files_numbers_bit_for_bit(stored, tmp_path):
    s = _copy(stored, tmp_path)
    first = s.trials()  # parses, writes the copies
    assert len(list((tmp_path / "S" / CACHE).iterdir())) == 5  # 2 trials, 2 ffs, reference
    again = Session.open(tmp_path / "S").trials()  # from the copies
    for a, b in zip(first, again, strict=True):
        for name in ("q", "qd", "qdd", "tau", "u_ff"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    trials, ffs = _parsed_by_hand(tmp_path / "S")
    for p, by_hand in zip(sorted((tmp_path / "S" / "trials").glob("*.csv")), trials, strict=True):
        table = cached_read_trial(p, text=p.read_text(), joints=3)
        assert table.source == str(p) and table.columns[0] == "t"
        assert np.array_equal(table.data, by_hand)
    for p, by_hand in zip(sorted((tmp_path / "S" / "feedforward").glob("*.csv")), ffs, strict=True):
        ff = read_feedforward(p, p.read_bytes(), 3)
        assert np.array_equal(np.column_stack([ff.t, ff.u_ff, ff.tau_ff]), by_hand)


def test_a_damaged_copy_is_parsed_again_and_rewritten(stored, tmp_path):
    s = _copy(stored, tmp_path)
    expected = _numbers(s.trials())
    cache = tmp_path / "S" / CACHE
    for p in cache.iterdir():
        raw = bytearray(p.read_bytes())
        raw[-3] ^= 0xFF  # the last number changed: its sha256 no longer matches
        p.write_bytes(bytes(raw))
    assert _same(_numbers(Session.open(tmp_path / "S").trials()), expected)
    assert _same(_numbers(Session.open(tmp_path / "S").trials()), expected)  # rewritten


def test_an_archived_read_only_session_reads_its_trials_without_copies(stored, tmp_path):
    s = _copy(stored, tmp_path)
    expected = _numbers(s.trials())
    shutil.rmtree(tmp_path / "S" / CACHE)
    for folder, _, _ in os.walk(tmp_path / "S"):
        os.chmod(folder, 0o555)
    try:
        if os.access(tmp_path / "S", os.W_OK):
            pytest.skip("running as a user who writes into read-only folders")
        assert _same(_numbers(Session.open(tmp_path / "S").trials()), expected)
        assert not (tmp_path / "S" / CACHE).exists()
    finally:
        for folder, _, _ in os.walk(tmp_path / "S"):
            os.chmod(folder, 0o755)
