"""The session's patient model: warm-started from the stored trials, reading only what it holds."""

from __future__ import annotations

import json

import numpy as np

from exo_ilc.session.providers import WINDOW_STATE, SessionPatientModel, default_providers
from exo_ilc.session.session import Session
from tests.support.sessions import make_session, synthetic_trial


def _counting(monkeypatch) -> list:
    loads = []
    real = Session.trial_table

    def load(self, record):
        loads.append(record["trial"])
        return real(self, record)

    monkeypatch.setattr(Session, "trial_table", load)
    return loads


def _held(model) -> list:
    return [m.q for m in model.identifier._trials]


def _full_replay(session) -> SessionPatientModel:
    from exo_ilc.sim.patient_model import PatientModel, PatientModelOptions

    def make():
        fb = session.feedback
        return PatientModel(session.model, session.reference, fb, PatientModelOptions())

    return SessionPatientModel(make, session.trials())


def test_a_new_process_reads_only_the_trials_the_identifier_holds(tmp_path, monkeypatch):
    s = make_session(tmp_path / "S", law="norm_optimal")
    for k in range(7):
        path = synthetic_trial(s, tmp_path / f"t{k}.csv", scale=1e-2 * (1 + 0.1 * k), seed=k)
        assert s.add(path).accepted
    loads = _counting(monkeypatch)

    def provided():
        session = Session.open(tmp_path / "S")
        return session, default_providers(session)["patient_model"](session.feedback)

    session, first = provided()  # no state yet: every learnable trial read
    assert sorted(loads) == list(range(1, 8))
    state = json.loads((tmp_path / "S" / WINDOW_STATE).read_text())
    assert len(state["trials"]) == 7 and len(state["held"]) == 4  # the window's four
    loads.clear()
    session, again = provided()  # the held four only
    assert sorted(loads) == [i + 1 for i in state["held"]]
    reference = _full_replay(session)
    for got in (first, again):
        assert len(_held(got)) == 4
        assert all(np.array_equal(a, b) for a, b in zip(_held(got), _held(reference), strict=True))
    # one more trial: the held four and the new one are read, the same window results
    assert session.add(synthetic_trial(session, tmp_path / "t7.csv", seed=7)).accepted
    loads.clear()
    session, third = provided()
    assert sorted(loads) == [i + 1 for i in state["held"]] + [8]
    reference = _full_replay(session)
    assert all(np.array_equal(a, b) for a, b in zip(_held(third), _held(reference), strict=True))


def test_an_exclusion_since_makes_it_read_every_trial_again(tmp_path, monkeypatch):
    s = make_session(tmp_path / "S", law="norm_optimal")
    for k in range(5):
        assert s.add(synthetic_trial(s, tmp_path / f"t{k}.csv", seed=k)).accepted
    default_providers(s)["patient_model"](s.feedback)  # the state written
    s.exclude(2, "the patient coughed")
    loads = _counting(monkeypatch)
    session = Session.open(tmp_path / "S")
    model = default_providers(session)["patient_model"](session.feedback)
    assert sorted(loads) == [1, 3, 4, 5]
    reference = _full_replay(session)
    assert all(np.array_equal(a, b) for a, b in zip(_held(model), _held(reference), strict=True))
