"""A patient the model did not make: MyoSuite's musculoskeletal arm as a plant.

:class:`MusculoskeletalPlant` runs a trial like :class:`~exo_ilc.sim.nonlinear.NonlinearPlant`
(same ``run_trial``, same :class:`~exo_ilc.sim.plant.TrialResult`), on MyoSuite's
``myoarm_r`` (MoBL-ARMS in MuJoCo: 63 muscles, a shoulder girdle that follows elevation,
joint damping) coupled to the exoskeleton's q1 (abduction), q2 (flexion), q3 (elbow):

* at every sample the exoskeleton measures (q, qd) from the model's coordinates through
  :class:`~exo_ilc.sim.myo.mapping.ShoulderMapping`, computes the outer-loop input
  ``u = u_ff + Kp (q_d - q) + Kv (qd_d - qd)`` and its computed torque on the controller's
  nominal arm, ``v = clip(A_nom(q) u + n_nom(q, qd))`` (eq. 9), and applies v, held over the
  sample, as generalized forces ``J^T (v1, v2, tau_psi, v3)`` on the model's shoulder and
  elbow coordinates (the same work as v on q1, q2, q3);
* the cuff holds the humerus' residual axial rotation psi with a stiff PD,
  ``tau_psi = -k (psi - psi_0) - d psid``;
* MuJoCo steps the model at the trial's dt (its semi-implicit Euler integrator, joint
  damping implicit); muscles get their tone and stretch reflex as excitations.

The optional extra: ``pip install exo-ilc[myo]`` (MyoSuite >= 3.0 brings MuJoCo and the
models); without it, constructing the plant raises :class:`~exo_ilc.errors.ExoIlcInputError`
with that line.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from exo_ilc.config.muscles import MUSCLE_GROUPS
from exo_ilc.control.base import TrialData
from exo_ilc.disturbance import Disturbance
from exo_ilc.dynamics.compiled.generic import rnea_kernel
from exo_ilc.dynamics.compiled.packing import pack_model
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged
from exo_ilc.sim.myo.mapping import ShoulderMapping, to_exo_kernel
from exo_ilc.sim.myo.model import (
    SHOULDER_JOINTS,
    MyoOptions,
    load_myoarm,
    muscles_of,
    require_mujoco,
)
from exo_ilc.sim.nonlinear import pd_reference
from exo_ilc.sim.plant import (
    Plant,
    PlantSpec,
    StateBound,
    TrialResult,
    check_trial_inputs,
    initial_state,
    register_plant,
)

__all__ = ["MusculoskeletalPlant"]


@njit(cache=True)
def _control(qpos, qvel, qadr, dadr, A, B, P, w, kp, kv, lim, tp, et, Fn, Gn, cuff, k,
             X, XD, U, V, S, qfrc, bound):  # fmt: skip
    """Sample k: measure, compute the torque, apply it to the model; False when out of bound.

    ``cuff = (psi_0, k_psi, d_psi, use_limit, use_eta)``; writes row k of X, XD, U, V, S and
    the coupled entries of ``qfrc`` (the model's applied generalized forces).
    """
    m = np.empty(5)
    md = np.empty(5)
    for i in range(5):
        m[i] = qpos[qadr[i]]
        md[i] = qvel[dadr[i]]
    x = np.empty(4)
    J = np.empty((4, 5))
    to_exo_kernel(A, B, P, m, x, J)
    xd = J @ md
    q = np.array([x[0], x[1], x[3]])
    qd = np.array([xd[0], xd[1], xd[3]])
    u = w - kp * q - kv * qd
    v = np.empty(3)
    rnea_kernel(Fn, Gn, q, qd, u, 1.0, v)
    for j in range(3):
        X[k, j], XD[k, j], U[k, j] = q[j], qd[j], u[j]
        if cuff[3] > 0.0 and abs(v[j]) > lim[j]:
            v[j] = lim[j] if v[j] > 0.0 else -lim[j]
            S[k, j] = True
        V[k, j] = v[j]
    tau = v + tp
    if cuff[4] > 0.0:  # eta as the nominal arm's torque A_nom(q) eta
        te = np.empty(3)
        rnea_kernel(Fn, Gn, q, np.zeros(3), et, 0.0, te)
        tau += te
    tx = np.array([tau[0], tau[1], -cuff[1] * (x[2] - cuff[0]) - cuff[2] * xd[2], tau[2]])
    f = J.T @ tx
    for i in range(5):
        qfrc[dadr[i]] = f[i]
    ok = True
    for j in range(3):
        if not (abs(q[j]) <= bound[0] and abs(qd[j]) <= bound[1]):  # also NaN
            ok = False
    return ok


@njit(cache=True)
def _reflex(actvel, inv_l0, idx, buf, k, delay, gain, threshold, tone, ctrl):
    """Excitations: tone plus the delayed stretch reflex of the muscles ``idx``."""
    rows = buf.shape[0]
    for i in range(idx.size):
        buf[k % rows, i] = actvel[idx[i]] * inv_l0[idx[i]]
    for a in range(ctrl.size):
        ctrl[a] = tone[a]
    if k >= delay:
        past = (k - delay) % rows
        for i in range(idx.size):
            a = idx[i]
            c = tone[a] + gain * max(0.0, buf[past, i] - threshold)
            ctrl[a] = min(1.0, max(0.0, c))


class MusculoskeletalPlant(Plant):
    """MyoSuite's myoarm_r driven by the exoskeleton's computed-torque loop.

    Parameters
    ----------
    nominal : ArmModel, optional
        The controller's model (eq. 9); default exo-ilc's default arm.
    passive_scale : float
        Passive muscle force relative to the shipped model's (1.0 = as shipped).
    tone : dict, optional
        Constant activation in [0, 1] per muscle group (``MUSCLE_GROUPS``, a muscle's name,
        or ``"all"``).
    spasticity : Spasticity or dict, optional
        The stretch reflex (gain, threshold, delay_ms, groups); default none.
    body_mass : float, optional
        kg; the arm's segment masses and inertias scaled to it; default as shipped.
    disturbance : Disturbance, optional
        eta(t) (rad/s^2), applied as the nominal arm's torque ``A_nom(q) eta``.
    saturate : bool
        Clip the exoskeleton's torques at ``effort_limit``.
    bound : StateBound, optional
    effort_limit : (3,) array_like, optional
        N m; default the nominal arm's URDF limits.
    axial_stiffness, axial_damping : float
        The cuff's hold on the humerus' axial rotation (N m/rad, N m s/rad).
    axial_hold : float
        The axial rotation psi the cuff holds (rad).

    Attributes
    ----------
    nominal : ArmModel
        The controller's model (what ``law_providers`` build on).
    n : int
        3.
    options : MyoOptions
    mapping : ShoulderMapping
        Built from the compiled model's own joint axes.
    model : mujoco.MjModel
        This plant's copy of the compiled model.
    disturbance, bound, saturate, effort_limit
        As on :class:`~exo_ilc.sim.nonlinear.NonlinearPlant`.

    Notes
    -----
    Recorded per sample: q, qd (measured through the mapping), u, the torque v and where it
    was clipped; ``qdd[k] = (qd[k+1] - qd[k]) / dt`` (the mean acceleration over the sample,
    what the semi-implicit step applied; the last sample repeats the one before). The trial
    starts from the model's pose of (q0, psi = axial_hold) with the girdle on its
    constraints; where the arm hangs (shoulder elevation 0, plane undefined) the plane is
    the reference's as it leaves that pose. Activations start at the tone.
    """

    name = "musculoskeletal"

    def __init__(
        self,
        nominal: ArmModel | None = None,
        passive_scale: float = 1.0,
        tone: dict | None = None,
        spasticity=None,
        body_mass: float | None = None,
        disturbance: Disturbance | None = None,
        saturate: bool = False,
        bound: StateBound | None = None,
        effort_limit=None,
        axial_stiffness: float = 50.0,
        axial_damping: float = 1.0,
        axial_hold: float = 0.0,
    ):
        mujoco, _ = require_mujoco()
        self.options = MyoOptions(
            passive_scale, {} if tone is None else tone, spasticity, body_mass
        )
        if nominal is None:
            from exo_ilc.urdf import default_urdf

            nominal = ArmModel.load(default_urdf())
        if not isinstance(nominal, ArmModel) or nominal.nq != 3:
            raise ExoIlcInputError("nominal: must be an ArmModel of 3 joints (q1, q2, q3)")
        self.nominal = nominal
        self.n = 3
        self.disturbance = disturbance if disturbance is not None else Disturbance.zero(3)
        if self.disturbance.n != 3:
            raise ExoIlcInputError(f"disturbance is for {self.disturbance.n} joints, need 3")
        self.saturate = bool(saturate)
        self.bound = bound or StateBound()
        limit = np.asarray(nominal.effort_limit if effort_limit is None else effort_limit, float)
        if limit.shape != (3,) or not np.all(limit > 0):
            raise ExoIlcInputError(f"effort_limit: must be 3 positive numbers, got {limit}")
        self.effort_limit = limit
        for key, value in (("axial_stiffness", axial_stiffness), ("axial_damping", axial_damping)):
            if not (isinstance(value, int | float) and value >= 0):
                raise ExoIlcInputError(f"{key}: must be a number >= 0, got {value!r}")
        self.axial_stiffness, self.axial_damping = float(axial_stiffness), float(axial_damping)
        self.axial_hold = float(axial_hold)
        self.model = load_myoarm(self.options)
        self._data = mujoco.MjData(self.model)
        m = self.model
        ids = [m.joint(name).id for name in SHOULDER_JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in ids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in ids])
        self.mapping = ShoulderMapping(m.jnt_axis[ids[0]], m.jnt_axis[ids[1]])
        self._tone = self._activation_vector()
        self._packed = pack_model(nominal.model)

    # ------------------------------------------------------------------ set-up
    def _actuators(self, names) -> np.ndarray:
        m = self.model
        present = {m.actuator(i).name for i in range(m.nu)}  # idle ones were removed
        ids = [m.actuator(a).id for a in muscles_of(names) if a in present]
        return np.array(ids, dtype=np.int64)

    def _activation_vector(self) -> np.ndarray:
        tone = np.zeros(self.model.nu)
        for group, a in self.options.tone.items():
            tone[self._actuators((group,))] = a
        return tone

    def use_controller(self, controller: ArmModel) -> None:
        """Use ``controller`` as the computed-torque model (eq. 9) from the next trial on.

        Parameters
        ----------
        controller : ArmModel
            A model of 3 joints (e.g. the patient's arm identified from the trials).
        """
        if not isinstance(controller, ArmModel) or controller.nq != 3:
            raise ExoIlcInputError("the controller model must be an ArmModel of 3 joints")
        self.nominal = controller
        self._packed = pack_model(controller.model)

    def model_state(self, q, qd, plane_hint: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The model's full (qpos, qvel) of an exoskeleton state, girdle on its constraints.

        Parameters
        ----------
        q, qd : (3,) array_like
            Exoskeleton angles and velocities; psi is held at ``axial_hold`` (rate 0).
        plane_hint : float
            The plane of elevation where the arm hangs.

        Returns
        -------
        qpos, qvel : arrays of the model's sizes
        """
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        x = np.array([q[0], q[1], self.axial_hold, q[2]])
        xd = np.array([qd[0], qd[1], 0.0, qd[2]])
        mc = self.mapping.to_model(x, plane_hint)
        mdc = self.mapping.model_velocity(mc, xd)
        m = self.model
        qpos, qvel = m.qpos0.copy(), np.zeros(m.nv)
        qpos[self._qadr], qvel[self._dadr] = mc, mdc
        joint = int(require_mujoco()[0].mjtEq.mjEQ_JOINT)
        for i in range(m.neq):  # the girdle follows: q1 = p(q2), a polynomial of degree 4
            if m.eq_type[i] != joint:
                continue
            j1, j2 = m.eq_obj1id[i], m.eq_obj2id[i]
            c = m.eq_data[i][:5]
            y, yd = qpos[m.jnt_qposadr[j2]], qvel[m.jnt_dofadr[j2]]
            qpos[m.jnt_qposadr[j1]] = c[0] + y * (c[1] + y * (c[2] + y * (c[3] + y * c[4])))
            qvel[m.jnt_dofadr[j1]] = yd * (c[1] + y * (2 * c[2] + y * (3 * c[3] + 4 * y * c[4])))
        return qpos, qvel

    def _plane_hint(self, reference, q0) -> float:
        """The plane of elevation as the reference leaves q0 (where the arm hangs)."""
        for qk in reference.q[1:]:
            if np.abs(qk[:2] - q0[:2]).max() > 1e-3:
                return float(self.mapping.to_model([qk[0], qk[1], self.axial_hold, qk[2]])[0])
        return 0.0

    def reset(self, q0, qd0, reference=None):
        """Put the model at the exoskeleton state (q0, qd0), activations at the tone.

        Parameters
        ----------
        q0, qd0 : (3,) array_like
        reference : Reference, optional
            Gives the plane of elevation where the arm hangs.

        Returns
        -------
        mujoco.MjData
            The plant's data, forward-computed.
        """
        mj, m, d = require_mujoco()[0], self.model, self._data
        hint = 0.0 if reference is None else self._plane_hint(reference, np.asarray(q0, float))
        qpos, qvel = self.model_state(q0, qd0, hint)
        mj.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = qpos, qvel
        d.act[:] = self._tone
        d.ctrl[:] = self._tone
        mj.mj_forward(m, d)
        return d

    # ------------------------------------------------------------------ trials
    def _diverged(self, reference, sample: int, why: str = "") -> SimulationDiverged:
        b = self.bound
        return SimulationDiverged(
            f"{self.name} plant: state left its bound (|q| <= {b.max_abs_q} rad, "
            f"|qd| <= {b.max_abs_qd} rad/s) or turned non-finite{why} at "
            f"t = {reference.t[sample]:.4f} s",
            sample=sample,
        )

    def run_trial(
        self, u_ff, reference, feedback, x0=None, eta=None, tau_patient=None
    ) -> TrialResult:
        """One trial of the MyoArm under the exoskeleton's computed-torque loop.

        Overrides :meth:`Plant.run_trial`, with the patient's torque as an extra input (as
        :meth:`~exo_ilc.sim.nonlinear.NonlinearPlant.run_trial`).

        Parameters
        ----------
        u_ff, reference, feedback, x0, eta
            As in :meth:`Plant.run_trial`.
        tau_patient : (N, 3) array, optional
            A voluntary torque (N m) on q1, q2, q3, added to the exoskeleton's clipped torque.

        Returns
        -------
        TrialResult
            With ``torque`` (the exoskeleton's v), ``saturated_mask``, ``saturated_samples``.
        """
        u_ff = check_trial_inputs(3, u_ff, reference, feedback, eta)
        eta = self._eta(reference, eta)
        q0, qd0 = initial_state(reference, x0)
        N = u_ff.shape[0]
        if tau_patient is None:
            tau_patient = np.zeros((N, 3))
        tau_patient = np.asarray(tau_patient, dtype=float)
        if tau_patient.shape != (N, 3) or not np.all(np.isfinite(tau_patient)):
            raise ExoIlcInputError(f"tau_patient must be a finite ({N}, 3) array")
        mj, m = require_mujoco()[0], self.model
        m.opt.timestep = reference.dt
        d = self.reset(q0, qd0, reference)
        W = u_ff + pd_reference(reference, feedback)
        X, XD, U, V = (np.zeros((N, 3)) for _ in range(4))
        S = np.zeros((N, 3), dtype=bool)
        Fn, Gn = self._packed
        cuff = np.array([self.axial_hold, self.axial_stiffness, self.axial_damping,
                         1.0 if self.saturate else 0.0, 1.0 if np.any(eta) else 0.0])  # fmt: skip
        bound = np.array([self.bound.max_abs_q, self.bound.max_abs_qd])
        A, B, P = self.mapping.A, self.mapping.B, self.mapping.P
        kp, kv, lim = feedback.kp, feedback.kv, self.effort_limit
        qpos, qvel, qfrc = d.qpos, d.qvel, d.qfrc_applied
        reflex = self._reflex_setup(reference.dt)
        bad_qacc = int(mj.mjtWarning.mjWARN_BADQACC)
        step1, step2 = mj.mj_step1, mj.mj_step2
        for k in range(N):
            step1(m, d)
            ok = _control(qpos, qvel, self._qadr, self._dadr, A, B, P, W[k], kp, kv, lim,
                          tau_patient[k], eta[k], Fn, Gn, cuff, k, X, XD, U, V, S, qfrc,
                          bound)  # fmt: skip
            if not ok:
                raise self._diverged(reference, k)
            if reflex is not None:
                _reflex(d.actuator_velocity, *reflex[:3], k, *reflex[3:], d.ctrl)
            if k < N - 1:
                step2(m, d)
            if k % 64 == 0 and d.warning[bad_qacc].number:
                raise self._diverged(reference, k, " (MuJoCo: bad acceleration)")
        QDD = np.empty_like(XD)
        QDD[:-1] = np.diff(XD, axis=0) / reference.dt
        QDD[-1] = QDD[-2]
        data = TrialData(
            reference.t, X, XD, QDD, U, u_ff, reference.q, reference.qd, reference.qdd,
            tau=V, saturated=S,
        )  # fmt: skip
        return TrialResult(
            data, torque=V, saturated_samples=int(S.any(axis=1).sum()), saturated_mask=S
        )

    def _reflex_setup(self, dt: float):
        """The reflex kernel's arguments after the actuator velocities, or None."""
        sp = self.options.spasticity
        if sp is None:
            return None
        m = self.model
        lr, rng = m.actuator_lengthrange, m.actuator_gainprm[:, :2]
        inv_l0 = (rng[:, 1] - rng[:, 0]) / (lr[:, 1] - lr[:, 0])  # 1 / L0 (MuJoCo's muscle)
        idx = self._actuators(sp.groups)
        delay = int(round(sp.delay_ms * 1e-3 / dt))
        buf = np.zeros((delay + 1, idx.size))
        return (inv_l0, idx, buf, delay, sp.gain, sp.threshold, self._tone)

    def describe(self) -> dict:
        """Name, the model and its options, the cuff, the nominal masses, saturation.

        Overrides :meth:`Plant.describe`.
        """
        return {
            "name": self.name,
            "model": "myoarm_r (MyoSuite)",
            "options": self.options.describe(),
            "muscle_groups": {g: list(v) for g, v in MUSCLE_GROUPS.items()},
            "axial_stiffness": self.axial_stiffness,
            "axial_damping": self.axial_damping,
            "axial_hold": self.axial_hold,
            "nominal_masses": [float(i.mass) for i in self.nominal.model.inertias[1:]],
            "saturate": self.saturate,
            "effort_limit": self.effort_limit.tolist(),
            "disturbance": self.disturbance.describe(),
        }


def _build(scenario, arms, bound, disturbance) -> MusculoskeletalPlant:
    """MyoSuite's arm under the nominal arm's computed torque (``[musculoskeletal]``)."""
    cfg, myo = scenario.config["nonlinear"], scenario.config["musculoskeletal"]
    spasticity = None
    if myo["spasticity_gain"] > 0:
        spasticity = {
            "gain": myo["spasticity_gain"],
            "threshold": myo["spasticity_threshold"],
            "delay_ms": myo["spasticity_delay_ms"],
            "groups": tuple(myo["spasticity_groups"]),
        }
    return MusculoskeletalPlant(
        nominal=arms.nominal,
        passive_scale=myo["passive_scale"],
        tone=dict(myo["tone"]) or None,
        spasticity=spasticity,
        body_mass=myo["body_mass"] or None,
        disturbance=disturbance if cfg["with_disturbance"] else None,
        saturate=cfg["saturate"],
        bound=bound,
        effort_limit=cfg["effort_limit"] or None,
    )


register_plant(
    PlantSpec(
        name="musculoskeletal",
        build=_build,
        section="musculoskeletal",
        needs_arms=True,
        playback_arm="nominal",
        patient_torque=True,
        description="MyoSuite's arm (MuJoCo muscles) coupled to the exoskeleton (myo extra)",
        playback_rank=2,
    )
)
