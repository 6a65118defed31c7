"""Every fast engine against its reference, through one contract.

:class:`EngineContract` holds the assertions: a fast computation and its reference give the
same arrays (to a tolerance per output, relative to the output's scale), the same masks and
counts exactly. Each subclass is one fast/reference pair over its cases:

* the compiled trial, 3-R fast path and generic kernels, against the plain reference engine
  (per-state Pinocchio calls, textbook RK4: :mod:`exo_ilc.sim.engines.reference`) on the
  paper arm, mismatched arms (masses, lengths) and robots that are not 3-R (UR5, Panda);
* the user-facing Pinocchio engine against the same reference;
* the 3-R fast path against the generic kernels on general 3-R geometries;
* batched trials against one-by-one trials (compiled kernel and plant);
* the generic RNEA / CRBA / ABA kernels against Pinocchio on random states.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.arm import paper_arm
from exo_ilc.config.scenario import load_scenario
from exo_ilc.dynamics import compiled
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.reference import Reference
from exo_ilc.sim.engines.pinocchio import pinocchio_trial
from exo_ilc.sim.engines.reference import reference_trial
from exo_ilc.sim.nonlinear import NonlinearPlant
from tests.support.robots import ROBOTS, RPR_URDF, erd_robots

OUTPUTS = ("q", "qd", "qdd", "u", "v")
EXACT = ("saturated", "bad", "saturated_samples")
PANDA = erd_robots() / "panda_description/urdf/panda.urdf"
MAX_Q, MAX_QD = 1e3, 1e4

#: What each contract measured (pair, case) -> {output: max abs difference}; printed with -s.
MEASURED: dict = {}


class EngineContract:
    """The assertions every fast/reference pair passes; subclasses give ``pair`` and cases.

    ``pair(case)`` returns two dicts of outputs (fast, reference). Continuous outputs agree
    to ``tolerance[name] * max(1, max |reference|)``; the outputs in :data:`EXACT` (masks,
    stop sample, clipped-sample count) are equal.
    """

    tolerance: dict = {}

    def pair(self, case):  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    @pytest.mark.slow
    def test_fast_agrees_with_reference(self, case):
        fast, ref = self.pair(case)
        assert fast.keys() == ref.keys()
        errors = {}
        for name, expected in ref.items():
            got = fast[name]
            assert np.shape(got) == np.shape(expected), name
            if name in EXACT:
                np.testing.assert_array_equal(got, expected, err_msg=name)
                continue
            assert np.all(np.isfinite(got)), name
            errors[name] = float(np.max(np.abs(np.asarray(got) - expected), initial=0.0))
            scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
            assert errors[name] <= self.tolerance[name] * scale, (name, errors[name])
        MEASURED[(type(self).__name__, case)] = errors
        print(type(self).__name__, case, {k: f"{v:.1e}" for k, v in errors.items()})


def _named(out) -> dict:
    return dict(zip((*OUTPUTS, *EXACT), out, strict=True))


def _free_model(path) -> pin.Model:
    """A robot from its URDF, dynamics only (mesh paths are not resolved)."""
    return pin.buildModelFromUrdf(str(path))


def _heavier_and_longer(model: pin.Model) -> pin.Model:
    """A mismatched copy: masses +20 %, the second joint's placement 10 % longer."""
    other = ArmModel(model, pin.GeometryModel(), pin.GeometryModel()).with_scaled_masses(1.2)
    other = pin.Model(other.model)
    other.jointPlacements[2].translation = other.jointPlacements[2].translation * 1.1
    return other


@pytest.fixture(scope="module")
def trials():
    """Trial inputs by name: (nominal, patient, w, kp, kv, eta, tau_p, limit, q0, qd0, dt)."""
    s = load_scenario()
    s.config["run"]["duration"] = 1.0
    ref, fb = s.reference(), s.feedback()
    eta = s.disturbance()(ref.t)
    params = paper_arm()
    paper = ArmModel.from_parameters(params).model
    arms = {
        "paper": (paper, paper),
        "paper_mass": (paper, ArmModel.from_parameters(params.scaled(mass_factor=1.2)).model),
        "paper_length": (paper, ArmModel.from_parameters(params.scaled(length_factor=1.2)).model),
    }
    rng = np.random.default_rng(11)
    out = {}
    for name, (nominal, patient) in arms.items():
        w = fb.kp * ref.q + fb.kv * ref.qd + rng.normal(size=ref.q.shape)
        tau_p = rng.normal(size=ref.q.shape) * 0.5
        args = [nominal, patient, w, fb.kp, fb.kv, eta, tau_p, None, ref.q[0], ref.qd[0], ref.dt]
        out[name] = args
        out[name + "_clipped"] = args[:7] + [np.array([4.0, 3.5, 1.1])] + args[8:]
    w = out["paper_mass"][2].copy()
    w[300:, 2] += 5e5  # a huge command on the elbow: the state leaves its bound
    out["paper_diverging"] = [*out["paper_mass"][:2], w, *out["paper_mass"][3:]]
    for name, path in (("ur5", ROBOTS["ur5"]), ("panda", PANDA)):
        nominal = _free_model(path)
        n = nominal.nq
        mid = 0.5 * (
            np.maximum(nominal.lowerPositionLimit, -1) + np.minimum(nominal.upperPositionLimit, 1)
        )
        move = Reference.quintic(mid + 0.3, 0.5, 1e-3, q_initial=mid)
        kp, kv = np.full(n, 25.0), np.full(n, 10.0)
        w = kp * move.q + kv * move.qd + rng.normal(size=move.q.shape)
        eta_n = 0.5 * np.sin(2 * np.pi * move.t[:, None] + np.arange(n))
        tau_p = rng.normal(size=move.q.shape) * 0.2
        patient = _heavier_and_longer(nominal)
        out[name] = [nominal, patient, w, kp, kv, eta_n, tau_p, None, move.q[0], move.qd[0],
                     move.dt]  # fmt: skip
        free = reference_trial(*out[name], MAX_Q, MAX_QD)
        limit = 0.7 * np.abs(free[4]).max(axis=0)  # limits the motion reaches: torques clip
        out[name + "_clipped"] = out[name][:7] + [limit] + out[name][8:]
    return out


def _reference(trials, case) -> dict:
    return _named(reference_trial(*trials[case], MAX_Q, MAX_QD))


def _compiled(trials, case, fast: bool) -> dict:
    nominal, patient, *rest = trials[case]
    packed = compiled.pack_model(nominal), compiled.pack_model(patient)
    return _named(compiled.trial_counted(*packed, *rest, MAX_Q, MAX_QD, fast=fast))


#: Measured: 1e-15 rad on q, 1e-12 on qdd (relative) over 1 s; asked: 1e-9 rad or better.
TRIAL_TOLERANCE = {"q": 1e-12, "qd": 1e-11, "qdd": 1e-10, "u": 1e-11, "v": 1e-11}
PAPER_CASES = ["paper", "paper_mass", "paper_length", "paper_clipped", "paper_mass_clipped",
               "paper_length_clipped", "paper_diverging"]  # fmt: skip


class TestCompiledFastPath(EngineContract):
    """The compiled trial on the 3-R fast path against the reference engine."""

    tolerance = TRIAL_TOLERANCE

    @pytest.fixture(params=PAPER_CASES)
    def case(self, request, trials):
        self.trials = trials
        packed = compiled.pack_model(trials[request.param][1])
        assert compiled.is_serial_3r(packed[0][None])  # this pair does test the fast path
        return request.param

    def pair(self, case):
        return _compiled(self.trials, case, fast=True), _reference(self.trials, case)


class TestCompiledGeneric(EngineContract):
    """The compiled trial on the generic kernels against the reference engine."""

    tolerance = TRIAL_TOLERANCE

    @pytest.fixture(params=[*PAPER_CASES, "ur5", "ur5_clipped", "panda", "panda_clipped"])
    def case(self, request, trials):
        self.trials = trials
        return request.param

    def pair(self, case):
        fast = _compiled(self.trials, case, fast=False)
        if case.endswith("_clipped"):
            assert fast["saturated_samples"] > 0  # the limits really clip
        assert (fast["bad"] > 300) == (case == "paper_diverging")
        return fast, _reference(self.trials, case)


class TestPinocchioEngine(EngineContract):
    """The user-facing Pinocchio engine (``engine="pinocchio"``) against the reference."""

    tolerance = TRIAL_TOLERANCE

    @pytest.fixture(params=["paper_mass", "paper_length_clipped", "paper_diverging", "ur5_clipped"])
    def case(self, request, trials):
        self.trials = trials
        return request.param

    def pair(self, case):
        fast = _named(pinocchio_trial(*self.trials[case], MAX_Q, MAX_QD))
        return fast, _reference(self.trials, case)


def _general_3r(seed, inertia_scale=1.0):
    """A serial 3-revolute chain with tilted axes and rotated, offset joint placements."""
    geo = np.random.default_rng(seed)
    rng = np.random.default_rng(seed)
    model = pin.Model()
    parent = 0
    axes = [np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0])]  # coordinate axes too
    for i in range(3):
        axis = axes[i] if i < len(axes) and seed % 2 == 0 else geo.normal(size=3)
        axis = axis / np.linalg.norm(axis)
        placement = pin.SE3(pin.rpy.rpyToMatrix(*geo.uniform(-np.pi, np.pi, 3)),
                            geo.normal(size=3) * 0.15)  # fmt: skip
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axis), placement, f"j{i}")
        L = rng.normal(size=(3, 3))
        inertia = pin.Inertia(
            inertia_scale * rng.uniform(0.5, 2.0),
            geo.normal(size=3) * 0.1,
            inertia_scale * (L @ L.T * 0.01 + np.eye(3) * 0.01),
        )
        model.inertias[jid] = inertia  # exact lever (appendBodyToJoint rounds m c / m)
        parent = jid
    return model


class TestFastPathAgainstGenericKernels(EngineContract):
    """The 3-R fast path (canonical joint frames) against the generic kernels.

    Tilted axes and rotated, offset placements; a patient with the same geometry (only the
    inertias differ: the kernels share its kinematics) and one with another; with and
    without clipping.
    """

    tolerance = {"q": 1e-11, "qd": 1e-11, "qdd": 1e-11, "u": 1e-11, "v": 1e-11}

    @pytest.fixture(params=[(s, p, c) for s in (1, 2) for p in ("shared", "other")
                            for c in (False, True)], ids=str)  # fmt: skip
    def case(self, request, trials):
        seed, patient, clip = request.param
        nominal = _general_3r(seed)
        other = (
            _general_3r(seed, inertia_scale=1.3) if patient == "shared" else _general_3r(seed + 10)
        )
        Fn, Fo = compiled.pack_model(nominal)[0], compiled.pack_model(other)[0]
        assert compiled.same_geometry(Fn, Fo) == (patient == "shared")
        P = compiled.pack3(Fn)  # proper rotations between canonical frames
        for i in range(3):
            R = P[i, :9].reshape(3, 3)
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        args = list(trials["paper"])
        rng = np.random.default_rng(seed)
        args[:2] = nominal, other
        args[6] = rng.normal(size=args[2].shape) * 0.2
        args[7] = np.array([2.0, 1.5, 0.8]) if clip else None
        self.trials = {str(request.param): args}
        return str(request.param)

    def pair(self, case):
        fast = _compiled(self.trials, case, fast=True)
        if self.trials[case][7] is not None:
            assert fast["saturated_samples"] > 0
        return fast, _compiled(self.trials, case, fast=False)


class TestBatchedTrials(EngineContract):
    """B trials in one call against the same trials one by one (bit for bit)."""

    tolerance = dict.fromkeys(OUTPUTS, 0.0)

    @pytest.fixture(params=["kernel", "kernel_generic", "plant"])
    def case(self, request, trials):
        self.trials = trials
        return request.param

    def pair(self, case):
        names = ["paper_clipped", "paper_mass_clipped", "paper_length_clipped"]
        if case == "kernel_generic":  # UR5: the generic kernels, a patient like the nominal
            names = ["ur5_clipped", "ur5", "ur5_clipped"]
        nominal, _, w, kp, kv, eta, _, limit, q0, qd0, dt = self.trials[names[0]]
        patients = [self.trials[c][1] for c in names[:2]] + [nominal]
        tau_p = np.stack([self.trials[c][6] for c in names])
        W = np.stack([self.trials[c][2] for c in names])
        half = W.shape[1] // 2
        tau_p[0, half:, -1] += 1e3  # the first trial leaves its bound; the others go on
        if case.startswith("kernel"):
            batch = compiled.trial_batch(
                compiled.stack_models([compiled.pack_model(nominal)] * 3),
                compiled.stack_models([compiled.pack_model(p) for p in patients]),
                W, kp, kv, eta, tau_p, limit, q0, qd0, dt, 20.0, 200.0,
            )  # fmt: skip
            ones = [
                compiled.trial_counted(
                    compiled.pack_model(nominal),
                    compiled.pack_model(p),
                    W[b],
                    kp,
                    kv,
                    eta,
                    tau_p[b],
                    limit,
                    q0,
                    qd0,
                    dt,
                    20.0,
                    200.0,
                )  # fmt: skip
                for b, p in enumerate(patients)
            ]
            assert batch[6][0] > half and list(batch[6][1:]) == [-1, -1]
            return _named(batch), _named([np.stack(x) for x in zip(*ones, strict=True)])
        s = load_scenario()
        s.config["run"]["duration"] = 1.0
        ref, fb = s.reference(), s.feedback()
        arms = [ArmModel(p, pin.GeometryModel(), pin.GeometryModel()) for p in patients]
        nominal_arm = ArmModel(nominal, pin.GeometryModel(), pin.GeometryModel())
        u_ff = W[1:] - (fb.kp * ref.q + fb.kv * ref.qd)
        plant = NonlinearPlant(nominal_arm, nominal_arm, s.disturbance(), saturate=True,
                               effort_limit=limit)  # fmt: skip
        batch = plant.run_batch(u_ff, ref, fb, tau_patient=tau_p[1:], patients=arms[1:])
        ones = [
            NonlinearPlant(
                arm, nominal_arm, s.disturbance(), saturate=True, effort_limit=limit
            ).run_trial(u_ff[b], ref, fb, tau_patient=tau_p[1 + b])
            for b, arm in enumerate(arms[1:])
        ]

        def fields(results):
            return {
                "q": [r.data.q for r in results],
                "qd": [r.data.qd for r in results],
                "qdd": [r.data.qdd for r in results],
                "u": [r.data.u for r in results],
                "v": [r.torque for r in results],
                "saturated": [r.saturated_mask for r in results],
                "saturated_samples": [r.saturated_samples for r in results],
            }

        return fields([batch.trial(b) for b in range(len(batch))]), fields(ones)


@pytest.fixture(scope="module")
def rpr_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("rpr") / "rpr.urdf"
    p.write_text(RPR_URDF)
    return p


class TestGenericKernelsAgainstPinocchio(EngineContract):
    """A, c, g, RNEA and forward dynamics of the generic kernels against Pinocchio."""

    tolerance = dict.fromkeys(("A", "c", "g", "tau", "qdd", "A_one"), 1e-10)

    @pytest.fixture(params=[*ROBOTS, "panda", "rpr"])
    def case(self, request, rpr_path):
        self.path = {**ROBOTS, "panda": PANDA, "rpr": rpr_path}[request.param]
        return request.param

    def pair(self, case):
        model = _free_model(self.path)
        data = model.createData()
        packed = compiled.pack_model(model)
        rng = np.random.default_rng(7)
        lo = np.maximum(model.lowerPositionLimit, -np.pi)
        hi = np.minimum(model.upperPositionLimit, np.pi)
        qs = rng.uniform(lo, hi, (50, model.nq))
        vs = rng.normal(size=qs.shape) * 2
        accs = rng.normal(size=qs.shape) * 5
        A, c, g = compiled.terms_batch(packed, qs, vs)
        fast = {"A": A, "c": c, "g": g, "tau": [], "qdd": [], "A_one": []}
        ref = {"A": [], "c": [], "g": [], "tau": [], "qdd": [], "A_one": []}
        for q, v, a in zip(qs, vs, accs, strict=True):
            M = pin.crba(model, data, q)
            M = np.triu(M) + np.triu(M, 1).T
            grav = pin.computeGeneralizedGravity(model, data, q)
            tau = pin.rnea(model, data, q, v, a)
            ref["A"].append(M)
            ref["A_one"].append(M)
            ref["g"].append(grav)
            ref["c"].append(pin.rnea(model, data, q, v, np.zeros(model.nv)) - grav)
            ref["tau"].append(tau)
            ref["qdd"].append(pin.aba(model, data, q, v, tau))
            fast["tau"].append(compiled.inverse_dynamics(packed, q, v, a))
            fast["qdd"].append(compiled.forward_dynamics(packed, q, v, tau))
            fast["A_one"].append(compiled.mass_matrix(packed, q))
        return ({k: np.asarray(x) for k, x in fast.items()},
                {k: np.asarray(x) for k, x in ref.items()})  # fmt: skip
