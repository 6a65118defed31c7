"""The models of the arm a law may ask for, built once per run from the run's own plant.

Laws never import Pinocchio (:mod:`exo_ilc.control`); those that need a model of the arm name
it in their registry entry and receive it through
:class:`~exo_ilc.control.registry.LawContext` ``providers``. :func:`law_providers` is the one
place a run (the paper job, ``compare``, cohorts) builds them:

* ``"torque_map"`` -- the inverse computed-torque map along the reference, on the
  controller's nominal model (assist-as-needed laws: the input at which the robot applies a
  given torque; :func:`~exo_ilc.sim.human.reference_torque_map`);
* ``"trial_torque_map"`` -- the computed-torque map along the last trial with the actuator
  limits of the next one (constrained ILC and anti-windup; only with saturation on;
  :func:`~exo_ilc.sim.torque_map.torque_providers`);
* ``"linearize"`` -- ``(q, qd, a) -> TorqueMap``: the controller's nominal computed torque
  along a trajectory with its state derivatives at the commands ``a``
  (:func:`~exo_ilc.sim.torque_map.torque_map_along`; the increment law);
* ``"patient_model"`` -- a factory ``(feedback, adaptive=False) -> PatientModel``: the patient's
  arm identified from the trials and the closed loop re-linearized along the last one
  (Newton-type ILC; :class:`~exo_ilc.sim.patient_model.PatientModel`). Each call starts a new
  identification history.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.reference import Reference
from exo_ilc.sim.human import reference_torque_map
from exo_ilc.sim.patient_model import PatientModel, PatientModelOptions
from exo_ilc.sim.plant import Plant
from exo_ilc.sim.torque_map import FatigueSchedule, linearize_provider, torque_providers

__all__ = ["law_providers"]


def law_providers(
    plant: Plant,
    reference: Reference,
    arms=None,
    fatigue: FatigueSchedule | None = None,
    patient_options: PatientModelOptions | None = None,
) -> dict:
    """Every provider of the registry's laws for one run on ``plant``.

    Parameters
    ----------
    plant : Plant
        The run's plant; the providers exist on every plant with a ``nominal``
        :class:`~exo_ilc.dynamics.rigid_body.ArmModel` (the controller's computed-torque
        model: the nonlinear arm, the musculoskeletal arm), not on the linearized loop.
    reference : Reference
    arms : ScenarioArms, optional
        The run's arms (default: the plant's nominal model is the controller's).
    fatigue : FatigueSchedule, optional
        Effort limits falling from trial to trial (``learning_options``'s ``before_trial``).
    patient_options : PatientModelOptions, optional
        Options of the ``"patient_model"`` provider's models (its ``adaptive`` is set by the
        law); default the rigid arm's (:class:`PatientModelOptions`).

    Returns
    -------
    dict
        Empty on a plant without a nominal arm (the linearized plant).
    """
    nominal = getattr(plant, "nominal", None)
    if not isinstance(nominal, ArmModel):
        return {}

    def patient_model(feedback, adaptive: bool = False) -> PatientModel:
        base = patient_options or PatientModelOptions()
        return PatientModel(nominal, reference, feedback, replace(base, adaptive=adaptive))

    out = {
        "torque_map": reference_torque_map(nominal, reference),
        "patient_model": patient_model,
        "linearize": linearize_provider(nominal),
    }
    out.update(torque_providers(arms or SimpleNamespace(nominal=nominal), plant, fatigue))
    return out
