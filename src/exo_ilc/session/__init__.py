"""A therapy session with a real exoskeleton: recorded trials in, the next feedforward out.

* :mod:`exo_ilc.session.store` -- the session folder: append-only records, atomic writes, the
  lock that serializes commands, recovery after a crash, stored files checked by sha256;
* :mod:`exo_ilc.session.schema` -- what ``session.json`` and the records must hold;
* :mod:`exo_ilc.session.formats` -- the feedforward and reference CSVs, hashes;
* :mod:`exo_ilc.session.ingest` -- what a trial must satisfy, its signals on the grid;
* :mod:`exo_ilc.session.status` -- the status table, JSON and figure;
* :mod:`exo_ilc.session.create` -- a new session folder, inputs checked before any write;
* :mod:`exo_ilc.session.providers` -- the models a session offers its law;
* :mod:`exo_ilc.session.session` -- :class:`~exo_ilc.session.session.Session`: create, add
  trials, status, the next feedforward;
* :mod:`exo_ilc.session.recorded` -- what a session has recorded, read and checked (records,
  stored trials and feedforwards, movement measures: the API other modules read);
* :mod:`exo_ilc.session.adding` -- a recorded trial in: checked, judged, learned from, recorded;
* :mod:`exo_ilc.session.watch` -- process trial files as the exoskeleton drops them;
* the command line is :mod:`exo_ilc.cli.session` (``exo-ilc session new | add | status | watch``).

The file contract is described in ``docs/session.md``.
"""

__all__ = ["DEFAULT_LAW"]


def __getattr__(name: str):
    """``DEFAULT_LAW``, read from the law registry on first use (PEP 562).

    The session's default law (the registry's ``session_default``): the toolkit's best for
    a patient whose model is uncertain. Evidence (docs/learning-the-patient.md): on the
    nonlinear arm with masses +20 %, lengths +20 % or both changed, Newton-type ILC on the arm
    identified from the trials brings every joint within 1e-3 rad by trial 3 (norm-optimal on
    the nominal model: trials 15-23). It needs the joint torques of each trial
    (``tau1..tau3``). Lazy, so that importing the session's store (``exo-ilc --help``) does
    not import the laws.
    """
    if name == "DEFAULT_LAW":
        from exo_ilc.control.registry import DEFAULT_SESSION_LAW

        globals()[name] = DEFAULT_SESSION_LAW
        return DEFAULT_SESSION_LAW
    raise AttributeError(f"module 'exo_ilc.session' has no attribute {name!r}")
