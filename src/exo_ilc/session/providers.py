"""Sim-layer models a session offers its law (:func:`default_providers`)."""

from __future__ import annotations

from exo_ilc.errors import ExoIlcInputError

__all__ = ["default_providers"]


def default_providers(session) -> dict:
    """Sim-layer models every session offers its law, beside ``session_trials``.

    ``"patient_model"``: the patient's arm identified from the session's trials (the
    Newton-type laws, :class:`~exo_ilc.sim.patient_model.PatientModel`); ``"linearize"``: the
    exoskeleton's computed torque along a trajectory with its derivatives (the increment
    law). A session's law is built anew for every ``add`` (each command is its own
    process), so the model is warm-started from every trial stored so far and the law's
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
        model = PatientModel(session.model, session.reference, feedback, PatientModelOptions())
        model.warm_start(session.trials())
        return model

    from exo_ilc.sim.torque_map import linearize_provider

    return {"patient_model": patient_model, "linearize": linearize_provider(session.model)}
