"""The nonlinear plant: the URDF arm under gravity, computed torque from a nominal model.

Forward dynamics of the arm (compiled numba kernels, or a loop of Pinocchio calls), fixed-step
RK4, with the computed-torque inner loop of eq. (9) evaluated at every RK4 stage from a
nominal model that may differ from the plant. eta enters as a generalized-acceleration
disturbance. With nominal == plant the acceleration is exactly u + eta and constant over a
step, which RK4 integrates exactly: the plant then agrees with the linearized one
(:class:`~exo_ilc.sim.linearized.LinearizedPlant`) to rounding. The engines themselves are
:func:`~exo_ilc.dynamics.compiled.trial.trial_counted` and
:func:`~exo_ilc.sim.engines.pinocchio.pinocchio_trial`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.disturbance import Disturbance
from exo_ilc.dynamics.compiled import pack_model, trial_batch, trial_counted
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged
from exo_ilc.reference import Reference
from exo_ilc.sim.engines.pinocchio import pinocchio_trial
from exo_ilc.sim.plant import (
    Plant,
    PlantSpec,
    StateBound,
    TrialResult,
    check_trial_inputs,
    diverged,
    initial_state,
    register_plant,
)

__all__ = ["ENGINES", "NonlinearPlant", "BatchResult", "pd_reference"]


_PD_REF: list = []


def pd_reference(reference: Reference, feedback: PDFeedback) -> np.ndarray:
    """``Kp q_d + Kv qd_d`` of a reference (N, n), kept for the last reference and gains.

    The part of ``w = u_ff + Kp q_d + Kv qd_d`` that does not change between trials (both
    nonlinear engines get ``w = u_ff`` plus it, so their arithmetic stays the same).

    Parameters
    ----------
    reference : Reference
    feedback : PDFeedback
    """
    kp, kv = feedback.kp, feedback.kv
    if _PD_REF:
        q, qd, kp0, kv0, out = _PD_REF
        if (
            q is reference.q
            and qd is reference.qd
            and np.array_equal(kp0, kp)
            and np.array_equal(kv0, kv)
        ):
            return out
    out = kp * reference.q + kv * reference.qd
    _PD_REF[:] = [reference.q, reference.qd, kp.copy(), kv.copy(), out]
    return out


ENGINES = ("pinocchio", "compiled")


class NonlinearPlant(Plant):
    """The URDF arm under gravity: forward dynamics, RK4, computed torque from a nominal model.

    Parameters
    ----------
    plant : ArmModel
        The real arm (e.g. the patient's).
    nominal : ArmModel, optional
        The controller's model; default the plant itself (perfect linearization).
    disturbance : Disturbance, optional
        eta(t), added to the generalized acceleration.
    saturate : bool
        Clip the torques at the plant's URDF effort limits.
    bound : StateBound, optional
    effort_limit : (n,) array_like, optional
        Torque limits (N m) that replace the URDF's when ``saturate`` is set (weaker
        actuators than the URDF states).
    engine : {"compiled", "pinocchio"}
        ``"compiled"`` (default): the whole trial in numba kernels
        (:mod:`exo_ilc.dynamics.compiled`), agreeing with the Pinocchio engine to 1e-9 rad
        over 100 learning iterations and more than 20 times faster; the first call on a
        machine compiles the kernels (cached on disk afterwards). ``"pinocchio"``: a
        Python loop of Pinocchio RNEA/ABA calls (:mod:`exo_ilc.sim.engines.pinocchio`).
        Both are tested against the plain reference engine
        (:mod:`exo_ilc.sim.engines.reference`).

    Notes
    -----
    At sample k, with x = (q, qd) measured: ``u = u_ff[k] + Kp (q_d[k] - q) + Kv (qd_d[k] -
    qd)``; the robot's torque ``v = clip(A_nom(q) u + n_nom(q, qd))`` (eq. 9, clipped at the
    effort limits when ``saturate``); the patient's arm moves with
    ``qdd = ABA_patient(q, qd, v + tau_patient[k]) + eta[k]`` -- the patient's voluntary torque
    is not limited by the robot's actuators. RK4 holds u, eta and tau_patient over the step
    and re-evaluates v at every stage from the stage state. Recorded: q, qd, the first-stage
    qdd, u, v and where v was clipped (first stage).
    """

    name = "nonlinear"

    def __init__(
        self,
        plant: ArmModel,
        nominal: ArmModel | None = None,
        disturbance: Disturbance | None = None,
        saturate: bool = False,
        bound: StateBound | None = None,
        effort_limit=None,
        engine: str = "compiled",
    ):
        self.plant = plant
        self.nominal = nominal if nominal is not None else plant
        self.n = plant.nq
        if self.nominal.nq != self.n:
            raise ExoIlcInputError(f"nominal model has {self.nominal.nq} joints, plant {self.n}")
        self.disturbance = disturbance if disturbance is not None else Disturbance.zero(self.n)
        if self.disturbance.n != self.n:
            raise ExoIlcInputError(f"disturbance is for {self.disturbance.n} joints, need {self.n}")
        self.saturate = saturate
        self.bound = bound or StateBound()
        limit = plant.effort_limit if effort_limit is None else effort_limit
        limit = np.asarray(limit, dtype=float)
        if limit.shape != (self.n,) or not np.all(limit > 0):
            raise ExoIlcInputError(f"effort limits must be {self.n} positive numbers: {limit}")
        self.effort_limit = limit
        if engine not in ENGINES:
            raise ExoIlcInputError(f"engine {engine!r} is not one of {list(ENGINES)}")
        self.engine = engine
        self._packed = None

    def use_controller(self, controller: ArmModel) -> None:
        """Use ``controller`` as the computed-torque model (eq. 9) from the next trial on.

        Parameters
        ----------
        controller : ArmModel
            E.g. the patient's arm identified from the trials so far (adaptive computed
            torque).
        """
        if not isinstance(controller, ArmModel) or controller.nq != self.n:
            raise ExoIlcInputError(f"the controller model must be an ArmModel of {self.n} joints")
        self.nominal = controller
        self._packed = None  # the compiled engine packs the models anew

    def _packed_models(self):
        """The packed (F, G) arrays of the nominal model and the plant (built once)."""
        if self._packed is None:
            nominal = pack_model(self.nominal.model)
            patient = nominal if self.plant is self.nominal else pack_model(self.plant.model)
            self._packed = (nominal, patient)
        return self._packed

    def _tau_patient(self, reference: Reference, tau_patient):
        if tau_patient is None:
            return None
        tau_patient = np.asarray(tau_patient, dtype=float)
        if tau_patient.shape != reference.q.shape:
            raise ExoIlcInputError(
                f"tau_patient must have shape {reference.q.shape}, got {tau_patient.shape}"
            )
        if not np.all(np.isfinite(tau_patient)):
            raise ExoIlcInputError("tau_patient contains NaN or Inf")
        return tau_patient

    def _diverged(self, reference: Reference, sample: int) -> SimulationDiverged:
        return diverged(self.name, self.bound, reference, sample)

    def run_trial(
        self, u_ff, reference, feedback, x0=None, eta=None, tau_patient=None
    ) -> TrialResult:
        """One trial of the nonlinear arm under computed-torque control (eq. 9).

        Overrides :meth:`Plant.run_trial`, with the patient's torque as an extra input.

        Parameters
        ----------
        u_ff, reference, feedback, x0, eta
            As in :meth:`Plant.run_trial`.
        tau_patient : (N, n) array, optional
            The patient's voluntary joint torque (N m), added to the robot's clipped torque
            and held over each sample interval; default none.

        Returns
        -------
        TrialResult
            With ``torque`` (the robot's torque v), ``saturated_mask`` and
            ``saturated_samples``.
        """
        u_ff = check_trial_inputs(self.n, u_ff, reference, feedback, eta)
        eta = self._eta(reference, eta)
        tau_patient = self._tau_patient(reference, tau_patient)
        q0, qd0 = initial_state(reference, x0)
        if self.engine == "compiled":
            engine, (nominal, patient) = trial_counted, self._packed_models()
        else:
            engine, nominal, patient = pinocchio_trial, self.nominal.model, self.plant.model
        w = u_ff + pd_reference(reference, feedback)
        limit = self.effort_limit if self.saturate else None
        Q, QD, QDD, U, V, S, bad, nsat = engine(
            nominal, patient, w, feedback.kp, feedback.kv, eta, tau_patient, limit, q0, qd0,
            reference.dt, self.bound.max_abs_q, self.bound.max_abs_qd,
        )  # fmt: skip
        if bad >= 0:
            raise self._diverged(reference, int(bad))
        return self._result(reference, u_ff, Q, QD, QDD, U, V, S, nsat)

    def _result(self, reference, u_ff, Q, QD, QDD, U, V, S, nsat=None) -> TrialResult:
        data = TrialData(
            reference.t, Q, QD, QDD, U, u_ff, reference.q, reference.qd, reference.qdd,
            tau=V, saturated=S,
        )  # fmt: skip
        if nsat is None:  # the compiled kernels count the clipped samples themselves
            nsat = S.any(axis=1).sum()
        return TrialResult(data, torque=V, saturated_samples=int(nsat), saturated_mask=S)

    def run_batch(
        self,
        u_ff,
        reference: Reference,
        feedback: PDFeedback,
        x0=None,
        eta=None,
        tau_patient=None,
        patients=None,
        parallel: bool = True,
    ) -> BatchResult:
        """Run B trials in one call with the compiled engine, in parallel over the cores.

        Parameters
        ----------
        u_ff : (B, N, n) array
            Feedforward of each trial.
        reference : Reference
            Shared by all trials.
        feedback : PDFeedback
        x0 : (q0, qd0) with shapes (n,) or (B, n), optional
            Initial states; default the reference's.
        eta, tau_patient : (N, n) or (B, N, n) arrays, optional
            Disturbance (default the plant's own) and patient torque (default none).
        patients : sequence of B ArmModel, optional
            The arm of each trial (same joints as the nominal model); default this plant's.
        parallel : bool
            Spread the trials over the cores (one thread per core on the nogil compiled kernel).

        Returns
        -------
        BatchResult
        """
        u_ff = np.asarray(u_ff, dtype=float)
        if u_ff.ndim != 3 or u_ff.shape[1:] != reference.q.shape:
            raise ExoIlcInputError(
                f"batched feedforward must have shape (B, {reference.n}, ...) = "
                f"(B, *{reference.q.shape}), got {u_ff.shape}"
            )
        if not np.all(np.isfinite(u_ff)):
            raise ExoIlcInputError("feedforward contains NaN or Inf")
        B = u_ff.shape[0]
        check_trial_inputs(self.n, u_ff[0], reference, feedback, None)
        eta = self._eta(reference, None) if eta is None else np.asarray(eta, dtype=float)
        for name, x in (("eta", eta), ("tau_patient", tau_patient)):
            if x is not None and np.shape(x) not in (reference.q.shape, (B, *reference.q.shape)):
                raise ExoIlcInputError(
                    f"{name} must have shape {reference.q.shape} or (B, *{reference.q.shape}), "
                    f"got {np.shape(x)}"
                )
        if x0 is None:
            q0, qd0 = reference.q[0], reference.qd[0]
        else:
            q0, qd0 = (np.asarray(x, dtype=float) for x in x0)
        nominal, own = self._packed_models()
        if patients is None:
            packed = [own] * B
        else:
            if len(patients) != B:
                raise ExoIlcInputError(f"{len(patients)} patients for {B} trials")
            for p in patients:
                if p.nq != self.n:
                    raise ExoIlcInputError(f"a patient's arm has {p.nq} joints, need {self.n}")
            packed = [pack_model(p.model) for p in patients]
        try:
            Fp = np.stack([p[0] for p in packed])
        except ValueError as exc:
            raise ExoIlcInputError("every patient's arm needs the same joints") from exc
        Gp = np.stack([p[1] for p in packed])
        Fn = np.broadcast_to(nominal[0], (B, *nominal[0].shape))
        Gn = np.broadcast_to(nominal[1], (B, 3))
        kp, kv = feedback.kp, feedback.kv
        w = u_ff + pd_reference(reference, feedback)
        limit = self.effort_limit if self.saturate else None
        Q, QD, QDD, U, V, S, bad, nsat = trial_batch(
            (Fn, Gn), (Fp, Gp), w, np.broadcast_to(kp, (B, self.n)),
            np.broadcast_to(kv, (B, self.n)), eta, tau_patient, limit, q0, qd0, reference.dt,
            self.bound.max_abs_q, self.bound.max_abs_qd, parallel=parallel,
        )  # fmt: skip
        return BatchResult(reference, u_ff, Q, QD, QDD, U, V, S, bad, self, nsat)

    def describe(self) -> dict:
        """Name, engine, plant and nominal URDFs and masses, saturation settings.

        Overrides :meth:`Plant.describe`.
        """
        return {
            "name": self.name,
            "engine": self.engine,
            "plant_urdf": None if self.plant.urdf_path is None else str(self.plant.urdf_path),
            "plant_masses": [float(i.mass) for i in self.plant.model.inertias[1:]],
            "nominal_masses": [float(i.mass) for i in self.nominal.model.inertias[1:]],
            "saturate": self.saturate,
            "effort_limit": self.effort_limit.tolist(),
            "disturbance": self.disturbance.describe(),
        }


@dataclass(frozen=True)
class BatchResult:
    """B trials of :meth:`NonlinearPlant.run_batch`: arrays with a leading batch axis.

    Attributes
    ----------
    reference : Reference
    u_ff : (B, N, n) array
    q, qd, qdd, u, torque : (B, N, n) arrays
        As in :class:`TrialResult` (``torque`` is the robot's torque v).
    saturated_mask : (B, N, n) bool array
    diverged : (B,) int array
        -1 where the trial completed, else the first sample out of bounds / non-finite
        (that trial's arrays are valid only before it).
    plant : NonlinearPlant
    saturated_samples : (B,) int array or None
        Per trial, the samples at which some torque was clipped (None: count from the mask).
    """

    reference: Reference
    u_ff: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    torque: np.ndarray
    saturated_mask: np.ndarray
    diverged: np.ndarray
    plant: NonlinearPlant
    saturated_samples: np.ndarray | None = None

    def __len__(self) -> int:
        return self.q.shape[0]

    def trial(self, b: int) -> TrialResult:
        """Trial b as a :class:`TrialResult`; raises SimulationDiverged if it diverged.

        Parameters
        ----------
        b : int
            Index of the trial in the batch.
        """
        if self.diverged[b] >= 0:
            raise self.plant._diverged(self.reference, int(self.diverged[b]))
        return self.plant._result(
            self.reference, self.u_ff[b], self.q[b], self.qd[b], self.qdd[b], self.u[b],
            self.torque[b], self.saturated_mask[b],
            None if self.saturated_samples is None else self.saturated_samples[b],
        )  # fmt: skip


def _build(scenario, arms, bound, disturbance) -> NonlinearPlant:
    """The patient's URDF arm under the nominal model's computed torque (``[nonlinear]``)."""
    cfg = scenario.config["nonlinear"]
    return NonlinearPlant(
        arms.patient,
        arms.nominal,
        disturbance if cfg["with_disturbance"] else None,
        saturate=cfg["saturate"],
        bound=bound,
        effort_limit=cfg["effort_limit"] or None,
        engine=cfg["engine"],
    )


register_plant(
    PlantSpec(
        name="nonlinear",
        build=_build,
        section="nonlinear",
        needs_arms=True,
        playback_arm="patient",
        patient_torque=True,
        description="the patient's arm (URDF) under computed torque + PD (eq. 9)",
        playback_rank=0,  # the patient's arm: what playback shows first
    )
)
