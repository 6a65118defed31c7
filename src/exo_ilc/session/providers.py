"""Sim-layer models a session offers its law (:func:`default_providers`).

The same trials give the same feedforward, bit for bit, whichever process computes it: a
``session add`` (a new process per trial, the law rebuilt from the stored trials), ``session
watch`` and ``session serve`` (one process, the law kept warm). Two things make that so:

* the patient model of every update starts from what the stored trials alone determine
  (:class:`SessionPatientModel`): the identifier holds the trials (its fit restarted at the
  prior each time, ``PatientIdentifier.warm_fit = False``), and the rest of the model's state
  is new for every trial, as in a new process;
* the update computes with one BLAS / OpenMP thread (:func:`single_threaded`): a threaded
  BLAS splits sums differently with the number of threads free, and on a loaded machine one
  thread is also the faster (an SVD of the identification's regressor took 0.6 s with two
  OpenBLAS threads on two busy cores, 5 ms with one).

A new process reads only the trials the identifier will hold, not every stored one (so an
``add`` at trial 20 reads no more than at trial 4): the identifier keeps a window of trials
(the most redundant one dropped), and which trials it held after the session's learnable
trials is kept in ``DIR/identification_window.json`` (through the store). When its list of
trials is how the session's list begins, the held ones and those after it are all that is
read; otherwise (an exclusion since, another version) every learnable trial is read, as
before. Either way the identifier ends up holding the same trials, in the same order.
"""

from __future__ import annotations

import contextlib
import json

from exo_ilc.errors import ExoIlcInputError

__all__ = ["default_providers", "SessionPatientModel", "single_threaded", "WINDOW_STATE"]

#: The session-relative file that names the trials the identifier held (a cache).
WINDOW_STATE = "identification_window.json"


@contextlib.contextmanager
def single_threaded():
    """Run the block with one BLAS and OpenMP thread (``threadpoolctl``), then restore."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


class SessionPatientModel:
    """The patient model a session's law calls once per trial: a function of the trials.

    Parameters
    ----------
    make : callable
        ``make() -> PatientModel``, a new model (nothing identified yet).
    trials : iterable of TrialData
        The session's stored trials the law learns from, oldest first (warm start).

    Attributes
    ----------
    identifier : PatientIdentifier
        The trials held (up to its window), kept from call to call.
    last : PatientModel
        The model of the latest call (its ``history``, ``accepted`` ...), for inspection.

    Notes
    -----
    The identifier (the trials held, up to its window) is kept from call to call; the model
    around it is made anew for every call, so a server that saw trials 1-5 answers trial 6
    exactly as a process that warm-started from trials 1-5 does.
    """

    def __init__(self, make, trials):
        self._make = make
        first = make()
        first.identifier.warm_fit = False
        with single_threaded():
            first.warm_start(trials)
        self.identifier = first.identifier
        self.last = first

    @classmethod
    def for_session(cls, make, session):
        """Warm-started from the session's learnable trials, reading only those it needs.

        Parameters
        ----------
        make : callable
            ``make() -> PatientModel``.
        session : Session

        Returns
        -------
        SessionPatientModel
        """
        records = session.store.records()
        learnable = session.learnable(records)
        shas = [r["sha256"] for r in learnable]
        probe = make()
        key = _window_key(probe)
        chosen = _window_state(session, key, shas)
        if chosen is None:
            chosen = list(range(len(shas)))
        trials = [session.recorded_trial(learnable[i], records) for i in chosen]
        out = cls(make, trials)
        held = [next((i for i, tr in zip(chosen, trials, strict=True) if m.tau is tr.tau), None)
                for m in out.identifier.held]  # fmt: skip
        if shas and None not in held:
            doc = {"key": key, "trials": shas, "held": held}
            with contextlib.suppress(OSError):  # a read-only (archived) session: no cache
                session.store.put(WINDOW_STATE, (json.dumps(doc) + "\n").encode())
        return out

    def __call__(self, trial):
        """The learned model after ``trial`` (what ``PatientModel.__call__`` returns).

        Parameters
        ----------
        trial : TrialData
            The trial just run.
        """
        model = self._make()
        model.identifier = self.identifier
        self.last = model
        with single_threaded():
            return model(trial)


def _window_key(model) -> str:
    """What the held trials depend on besides the trials: the identifier's settings."""
    ident, o = model.identifier, model.options
    parts = (ident.window, ident.stride, ident.smoothing, o.position_smoothing, 1)
    return ",".join(str(x) for x in parts)


def _window_state(session, key: str, shas: list) -> list | None:
    """Indices of the learnable trials to read: the held ones and those after, or None."""
    try:
        doc = json.loads(session.store.path(WINDOW_STATE).read_bytes())
        known, held = doc["trials"], doc["held"]
        ok = doc["key"] == key and isinstance(known, list) and isinstance(held, list)
    except (OSError, ValueError, KeyError, TypeError, ExoIlcInputError):
        return None
    if not (ok and known == shas[: len(known)] and held == sorted(set(held))):
        return None
    if not all(isinstance(i, int) and 0 <= i < len(known) for i in held):
        return None
    return held + list(range(len(known), len(shas)))


def default_providers(session) -> dict:
    """Sim-layer models every session offers its law, beside ``session_trials``.

    ``"patient_model"``: the patient's arm identified from the session's trials (the
    Newton-type laws, :class:`~exo_ilc.sim.patient_model.PatientModel` inside a
    :class:`SessionPatientModel`), warm-started from every trial stored so far; ``"linearize"``:
    the exoskeleton's computed torque along a trajectory with its derivatives (the increment
    law); the law's
    update then adds the new one. Adaptive computed torque is refused: the exoskeleton's own
    controller holds that model, and a session only hands it a feedforward.

    Parameters
    ----------
    session : Session

    Returns
    -------
    dict of str to callable
    """
    from exo_ilc.sim.patient_model import PatientModel, PatientModelOptions

    def patient_model(feedback, adaptive: bool = False):
        if adaptive:
            raise ExoIlcInputError(
                "a session cannot change the exoskeleton's computed-torque model: use "
                "newton_ilc, whose learned model goes into the feedforward"
            )

        def make():
            return PatientModel(session.model, session.reference, feedback, PatientModelOptions())

        return SessionPatientModel.for_session(make, session)

    from exo_ilc.sim.torque_map import linearize_provider

    return {"patient_model": patient_model, "linearize": linearize_provider(session.model)}
