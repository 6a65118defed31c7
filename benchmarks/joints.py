"""Arms of 3 to 9 joints: cost per trial of both engines, agreement, learning on 7 joints.

    python benchmarks/joints.py [--json FILE] [--only cost,robots,seven,rodrigues] [--quick]

Parts (keys of the JSON, ``benchmarks/joints.json`` by default):

* ``cost`` -- time per nonlinear trial (5 s at 1 ms, 5001 RK4 steps, patient masses x 1.2,
  zero feedforward, PD feedback) against the number of joints, compiled engine and Pinocchio
  engine in the same process, and their ratio. Goal: ratio >= 20 at 7 joints (as at 3).
  Chains: the paper's 3-joint arm; 4, 6 and 9 joints built from the 7-joint arm's joints
  (:func:`limb`: the shoulder and elbow; the 7 without wrist deviation; the 7 behind a
  two-joint shoulder girdle); the 7-joint arm; and two robots of example-robot-data as
  shipped (UR5, 6 joints; Panda to ``panda_hand``, 7 joints).
* ``robots`` -- UR5, Panda (tip ``panda_hand``) and z1 loaded from their own URDF as the
  exoskeleton's chain: largest |q| difference over a trial, compiled vs Pinocchio engine and
  both vs the plain reference engine (goal <= 1e-9 rad), and 5 trials of ``pd_type``.
* ``seven`` -- the 7-joint arm, masses +20 %: ``newton_ilc``, max |e| per trial and joint
  (goal: <= 1e-3 rad on every joint by trial 3); the nominal arm with the shoulder's and the
  elbow's actuators at 85 % of the torque the motion needs (as ``weak_actuators`` on the
  3-joint arm, :func:`weak_limits`) and saturation: ``constrained_newton_ilc``, clipped
  samples per trial (goal: none after trial 3), the motion in 0.5, 1, 2 s (and 95 % in 2 s).
* ``rodrigues`` -- the Rodrigues model against Pinocchio on the 7-joint arm (A, c, g on
  random states; goal <= 1e-12).

Nothing is asserted: goals are targets, the table says whether they were met.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_ilc.arm import JointSpec, LimbParameters, _deg, arm_from_anthropometry, paper_arm
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.interrupt import Interrupted, exit_code, interruptible
from exo_ilc.reference import Reference
from exo_ilc.segment import frustum_segment
from exo_ilc.sim.engines.reference import reference_trial
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.nonlinear import NonlinearPlant, pd_reference
from exo_ilc.sim.providers import law_providers
from exo_ilc.urdf import build_models

HERE = Path(__file__).resolve().parent
PARTS = ("cost", "robots", "seven", "rodrigues")


# ------------------------------------------------------------------------------ the chains
def limb(joints: int) -> LimbParameters:
    """An arm of 4, 6, 7 or 9 revolute joints from the 7-joint arm's joints and segments.

    4: shoulder (3 axes) and elbow, the elbow carrying the forearm; 6: the 7-joint arm
    without wrist deviation (wrist flexion carries the hand); 7: the 7-joint arm; 9: the
    7-joint arm below a two-joint shoulder girdle (a massless link turning about the forward
    axis, then a 0.15 m, 1.5 kg clavicle-like segment turning about the lateral axis, the
    shoulder at its end).

    Parameters
    ----------
    joints : {4, 6, 7, 9}
        Number of joints.
    """
    seven = arm_from_anthropometry(joints=7)
    spec = list(seven.joints)
    segments = {s.name: s for s in seven.segments}
    if joints == 4:
        spec = spec[:3] + [replace(spec[3], child=segments["forearm"])]
    elif joints == 6:
        spec = spec[:5] + [replace(spec[5], child=segments["hand"])]
    elif joints == 9:
        # named as a link exo_ilc.urdf has a colour for (the 7-joint arm has no such link)
        girdle = frustum_segment("forearm_hand", 0.15, 1.5, 0.5, 1070.0, 0.15)
        spec = [
            JointSpec("girdle_elevation", (1.0, 0.0, 0.0), _deg(-10, 30, 4.0, 40.0), "girdle_1"),
            JointSpec("girdle_protraction", (0.0, 1.0, 0.0), _deg(-20, 20, 4.0, 40.0), girdle),
        ] + spec
    elif joints != 7:
        raise ValueError(f"no {joints}-joint limb")
    return LimbParameters(tuple(spec), name=f"exo_arm{joints}", source=seven.source)


def erd_robots() -> Path:
    """The robots folder of the installed example-robot-data."""
    import importlib.metadata

    share = importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    return Path(str(share)) / "example-robot-data" / "robots"


#: example-robot-data robots used as the exoskeleton's chain: (URDF below robots/, tip link).
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", None),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "z1": ("z1_description/urdf/z1.urdf", None),
}


def robot(name: str) -> ArmModel:
    """An example-robot-data robot from its own URDF (meshes resolved), as an ArmModel.

    Parameters
    ----------
    name : str
        A key of :data:`ROBOTS`.
    """
    rel, tip = ROBOTS[name]
    path = erd_robots() / rel
    built = build_models(path, tip=tip)
    return ArmModel(built.model, built.collision_model, built.visual_model, path)


def chains(quick: bool = False) -> dict:
    """The (nominal, patient) arms of the cost table, by label; patient masses x 1.2."""
    out = {"3: paper arm": ArmModel.from_parameters(paper_arm())}
    for n in (4, 6, 7, 9):
        label = "7: 7-joint arm" if n == 7 else f"{n}: built from the 7-joint arm"
        out[label] = ArmModel.from_parameters(limb(n))
    if not quick:
        out["6: UR5"] = robot("ur5")
        out["7: Panda to panda_hand"] = robot("panda")
    return {k: (arm, arm.with_scaled_masses(1.2)) for k, arm in out.items()}


# ----------------------------------------------------------------------- motion and gains
def motion(arm: ArmModel, duration: float, dt: float, amplitude: float = 0.4) -> Reference:
    """A rest-to-rest quintic of every joint, inside its range and away from its limits.

    Each joint starts at ``lower + 0.3 (upper - lower)`` clipped to [-0.3, 0.3] rad and
    moves by ``amplitude`` rad (or a third of its range if smaller) towards the middle of
    its range; joints with an infinite range start at 0.

    Parameters
    ----------
    arm : ArmModel
    duration, dt : float
        Length and sample time (s).
    amplitude : float
        Largest joint excursion (rad).
    """
    lo = np.maximum(arm.model.lowerPositionLimit, -np.pi)
    hi = np.minimum(arm.model.upperPositionLimit, np.pi)
    mid = 0.5 * (lo + hi)
    q0 = np.clip(lo + 0.3 * (hi - lo), -0.3, 0.3)
    step = np.minimum(amplitude, (hi - lo) / 3)
    q1 = q0 + np.sign(mid - q0 + 1e-12) * step
    return Reference.quintic(q1, duration, dt, q0)


def pd_gains(wn: float = 20.0, zeta: float = 1.0, n: int = 7) -> PDFeedback:
    """Computed-torque PD gains of a critically damped loop: Kp = wn^2, Kv = 2 zeta wn.

    Parameters
    ----------
    wn : float
        Natural frequency (rad/s) of every joint's error dynamics.
    zeta : float
        Damping ratio.
    n : int
        Number of joints.
    """
    return PDFeedback(np.full(n, wn * wn), np.full(n, 2.0 * zeta * wn))


def machine() -> dict:
    """Where and when the figures were measured."""
    import numba

    versions = {m.__name__: m.__version__ for m in (np, pin, numba)}
    return {"python": platform.python_version(), **versions, "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
            "load_average": os.getloadavg()[0]}  # fmt: skip


# ------------------------------------------------------------------------------------ cost
def _best(f, repeat: int) -> float:
    """Smallest thread CPU time of ``repeat`` calls of f (insensitive to other jobs)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.thread_time()
        f()
        best = min(best, time.thread_time() - start)
    return best


def bench_cost(quick: bool) -> dict:
    """Time per trial of both engines against the number of joints (see the module notes)."""
    duration, dt = (0.5, 0.001) if quick else (5.0, 0.001)
    rows = {}
    for label, (nominal, patient) in chains(quick).items():
        ref = motion(nominal, duration, dt)
        fb = pd_gains(n=nominal.nq)
        u_ff = np.zeros_like(ref.q)
        plants = {e: NonlinearPlant(patient, nominal, engine=e) for e in ("compiled", "pinocchio")}
        start = time.perf_counter()
        first = plants["compiled"].run_trial(u_ff, ref, fb)  # compile or load the cache
        load = time.perf_counter() - start
        other = plants["pinocchio"].run_trial(u_ff, ref, fb)
        times = {}
        for (e, plant), repeat in zip(plants.items(), (7, 3), strict=True):
            times[e] = _best(lambda p=plant, u=u_ff, r=ref, f=fb: p.run_trial(u, r, f),
                             2 if quick else repeat)  # fmt: skip
        rows[label] = {
            "joints": nominal.nq,
            "samples": ref.n_samples if hasattr(ref, "n_samples") else len(ref.t),
            "compiled_s": times["compiled"],
            "pinocchio_s": times["pinocchio"],
            "ratio": times["pinocchio"] / times["compiled"],
            "compiled_us_per_step": times["compiled"] / len(ref.t) * 1e6,
            "pinocchio_us_per_step": times["pinocchio"] / len(ref.t) * 1e6,
            "first_call_s": load,
            "max_abs_q_diff_rad": float(np.abs(first.data.q - other.data.q).max()),
        }
        print(f"  {label}: {rows[label]['ratio']:.1f}", file=sys.stderr, flush=True)
    return {"duration_s": duration, "dt_s": dt, "rows": rows}


# ---------------------------------------------------------------------------------- robots
def engine_agreement(nominal: ArmModel, patient: ArmModel, ref: Reference, fb: PDFeedback):
    """Largest |q| differences over one trial: compiled, Pinocchio and the reference engine.

    The trial: feedforward ``0.5 sin(2 pi t)`` rad/s^2 on every joint (a nonzero command
    away from the reference's own), patient ``patient`` under computed torque from
    ``nominal``, no saturation.

    Parameters
    ----------
    nominal, patient : ArmModel
    ref : Reference
    fb : PDFeedback

    Returns
    -------
    dict
        ``compiled_vs_pinocchio``, ``compiled_vs_reference``, ``pinocchio_vs_reference``
        (rad).
    """
    u_ff = 0.5 * np.sin(2 * np.pi * ref.t)[:, None] * np.ones(nominal.nq)
    q = {
        e: NonlinearPlant(patient, nominal, engine=e).run_trial(u_ff, ref, fb).data.q
        for e in ("compiled", "pinocchio")
    }
    w, eta = u_ff + pd_reference(ref, fb), np.zeros_like(ref.q)
    q["reference"] = reference_trial(
        nominal.model, patient.model, w, fb.kp, fb.kv, eta, None, None, ref.q[0], ref.qd[0],
        ref.dt, 20.0, 200.0,
    )[0]  # fmt: skip
    pairs = (("compiled", "pinocchio"), ("compiled", "reference"), ("pinocchio", "reference"))
    return {f"{a}_vs_{b}": float(np.abs(q[a] - q[b]).max()) for a, b in pairs}


def learn(plant: NonlinearPlant, law: str, params: dict, ref: Reference, fb, trials: int):
    """``trials`` trials of a registry law on ``plant``; the run (see :func:`run_learning`).

    Parameters
    ----------
    plant : NonlinearPlant
    law : str
        A name of :data:`exo_ilc.control.registry.LAWS`.
    params : dict
        The law's gains.
    ref : Reference
    fb : PDFeedback
    trials : int
    """
    ctx = LawContext(fb, ref.dt, len(ref.t), providers=law_providers(plant, ref))
    built, feedback = make_law(law, ctx, params)
    return run_learning(plant, built, feedback, ref, trials)


def bench_robots(quick: bool) -> dict:
    """Engines' agreement and 5 trials of ``pd_type`` on example-robot-data robots."""
    duration, dt = (0.3, 0.002) if quick else (2.0, 0.001)
    out = {}
    for name in ROBOTS:
        nominal = robot(name)
        patient = nominal.with_scaled_masses(1.2)
        ref = motion(nominal, duration, dt)
        fb = pd_gains(20.0, 1.0, nominal.nq)
        row = {"joints": nominal.nq, "joint_names": list(nominal.joint_names)}
        row.update(engine_agreement(nominal, patient, ref, fb))
        run = learn(NonlinearPlant(patient, nominal), "pd_type", {}, ref, fb, 5)
        row["pd_type_trials"] = run.iterations
        row["pd_type_max_abs_error_rad"] = run.records["max_abs_error"].max(axis=1).tolist()
        row["stopped"] = run.stopped
        out[name] = row
        print(f"  {name}: {row['compiled_vs_pinocchio']:.1e} rad", file=sys.stderr, flush=True)
    return {"duration_s": duration, "dt_s": dt, "pd": "Kp = 400, Kv = 40 (wn 20 rad/s)",
            "patient": "masses x 1.2", "rows": out}  # fmt: skip


# ----------------------------------------------------------------------------------- seven
#: The 7-joint motion (deg): start and end of every joint, shoulder flexion below 50 deg
#: (the three-axis shoulder is singular at 90 deg).
SEVEN_MOTION = {
    "shoulder_abduction": (10.0, 40.0),
    "shoulder_flexion": (5.0, 45.0),
    "shoulder_internal_rotation": (0.0, 30.0),
    "elbow_flexion": (10.0, 80.0),
    "forearm_pronation": (0.0, 40.0),
    "wrist_flexion": (0.0, 30.0),
    "wrist_radial_deviation": (0.0, -15.0),
}


def seven_reference(duration: float, dt: float) -> Reference:
    """Rest-to-rest quintic of the 7-joint arm through :data:`SEVEN_MOTION`.

    Parameters
    ----------
    duration, dt : float
        Length and sample time (s).
    """
    q0, q1 = np.radians(np.array(list(SEVEN_MOTION.values()))).T
    return Reference.quintic(q1, duration, dt, q0)


#: PD feedback of the 7-joint runs, every joint: Kp = 225, Kv = 30 (wn 15 rad/s, critically
#: damped). Stiffer than the paper arm's (wn 1.4-5): computed torque makes each joint a unit
#: mass, the light wrist and forearm are driven by the proximal joints' model error, and the
#: stiffer loop keeps trial 1 within 0.07 rad, where newton_ilc's linearization holds.
SEVEN_WN = 15.0


def weak_limits(arm: ArmModel, ref: Reference, fraction: float = 0.85, joints: int = 4):
    """Torque limits: ``fraction`` of the peak |torque| the motion needs on the first joints.

    As ``weak_actuators`` on the 3-joint arm (85 % of the need): the shoulder's three joints
    and the elbow get ``fraction`` of the peak |inverse-dynamics torque| along ``ref``; the
    forearm and wrist keep the URDF's limits (5-6 N m, some 50 times what this motion needs).
    With every joint at 85 % the PD-only first trial leaves the state bound (|qd| > 200
    rad/s) at t = 0.90, 1.72, 2.04, 3.70 s of the 1, 2, 3, 5 s motions (benchmarks/README.md).

    Parameters
    ----------
    arm : ArmModel
    ref : Reference
    fraction : float
    joints : int
        How many joints from the shoulder out get the weak limits.
    """
    data = arm.workspace()
    states = zip(ref.q, ref.qd, ref.qdd, strict=True)
    tau = np.array([pin.rnea(arm.model, data, q, v, a) for q, v, a in states])
    limit = arm.effort_limit.copy()
    limit[:joints] = fraction * np.abs(tau[:, :joints]).max(axis=0)
    return limit


def seven_runs(duration: float, dt: float, trials: int) -> dict:
    """newton_ilc on the 7-joint arm with masses +20 %.

    Parameters
    ----------
    duration, dt : float
        Trial length and sample time (s).
    trials : int
        Trials per run.

    Returns
    -------
    dict
    """
    params = arm_from_anthropometry(joints=7)
    nominal = ArmModel.from_parameters(params)
    patient = ArmModel.from_parameters(params.scaled(mass_factor=1.2))
    ref = seven_reference(duration, dt)
    start = time.perf_counter()
    run = learn(NonlinearPlant(patient, nominal), "newton_ilc", {}, ref, pd_gains(SEVEN_WN, 1.0, 7),
                trials)  # fmt: skip
    return {
        "duration_s": duration,
        "dt_s": dt,
        "joints": list(nominal.joint_names),
        "seconds": time.perf_counter() - start,
        "max_abs_error_rad": run.records["max_abs_error"].tolist(),
        "first_within_1e-3": run.first_within(1e-3),
        "stopped": run.stopped,
    }


def weak_runs(duration: float, dt: float, trials: int, fraction: float = 0.85) -> dict:
    """constrained_newton_ilc on the 7-joint arm with weak actuators (:func:`weak_limits`).

    As ``weak_actuators``: the patient is the nominal arm, saturation on.

    Parameters
    ----------
    duration, dt : float
        Trial length and sample time (s).
    trials : int
        Trials per run.
    fraction : float
        Of the need, on the weak joints (:func:`weak_limits`).

    Returns
    -------
    dict
    """
    nominal = ArmModel.from_parameters(arm_from_anthropometry(joints=7))
    ref = seven_reference(duration, dt)
    limit = weak_limits(nominal, ref, fraction)
    plant = NonlinearPlant(nominal, nominal, saturate=True, effort_limit=limit)
    start = time.perf_counter()
    run = learn(plant, "constrained_newton_ilc", {}, ref, pd_gains(SEVEN_WN, 1.0, 7), trials)
    return {
        "duration_s": duration,
        "dt_s": dt,
        "fraction": fraction,
        "seconds": time.perf_counter() - start,
        "effort_limit_Nm": limit.tolist(),
        "clipped_samples": run.saturated_samples.tolist(),
        "clipped_samples_per_joint": run.records["saturated_samples"].tolist(),
        "max_abs_error_rad": run.records["max_abs_error"].tolist(),
        "stopped": run.stopped,
    }


#: (duration, dt, fraction of the need) of the weak-actuator runs.
WEAK_SETTINGS = ((0.5, 0.005, 0.85), (1.0, 0.004, 0.85), (2.0, 0.002, 0.85), (2.0, 0.002, 0.95))


def bench_seven(quick: bool) -> dict:
    """The 7-joint goals (see the module notes)."""
    trials = 3 if quick else 6
    out = seven_runs(*((0.5, 0.005) if quick else (2.0, 0.002)), trials)
    out["weak"] = [weak_runs(T, dt, trials, f) for T, dt, f in WEAK_SETTINGS[: 1 if quick else 4]]
    return out


# ------------------------------------------------------------------------------- rodrigues
def rodrigues_agreement(states: int = 200, seed: int = 0) -> dict:
    """Largest differences of A, c and g, Rodrigues model vs Pinocchio, 7-joint arm.

    Parameters
    ----------
    states : int
        Random states (q in the joint ranges, |qd| <= 2 rad/s).
    seed : int
    """
    from exo_ilc.dynamics.rodrigues import RodriguesModel
    from exo_ilc.urdf import default_urdf

    path = default_urdf(joints=7)
    rod = RodriguesModel.from_urdf(path)
    arm = ArmModel.load(path)
    data = arm.workspace()
    rng = np.random.default_rng(seed)
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    worst = {"A": 0.0, "c": 0.0, "g": 0.0}
    for _ in range(states):
        q, qd = rng.uniform(lo, hi), rng.uniform(-2, 2, 7)
        A, c, g = rod.terms(q, qd)
        ref = {
            "A": pin.crba(arm.model, data, q),
            "c": pin.rnea(arm.model, data, q, qd, np.zeros(7))
            - pin.computeGeneralizedGravity(arm.model, data, q),
            "g": pin.computeGeneralizedGravity(arm.model, data, q),
        }
        ref["A"] = np.triu(ref["A"]) + np.triu(ref["A"], 1).T
        for key, x in zip("Acg", (A, c, g), strict=True):
            worst[key] = max(worst[key], float(np.abs(x - ref[key]).max()))
    return {"states": states, **{f"max_abs_{k}_diff": v for k, v in worst.items()}}


def bench_rodrigues(quick: bool) -> dict:
    """The Rodrigues goal (see the module notes)."""
    return rodrigues_agreement(20 if quick else 500)


# ------------------------------------------------------------------------------------ main
def table(results: dict) -> str:
    """The markdown tables of the figures in ``results``.

    Parameters
    ----------
    results : dict
        The JSON of a run.
    """
    out = []
    if "cost" in results:
        c = results["cost"]
        out += [
            f"Time per trial ({c['duration_s']:g} s at {c['dt_s'] * 1e3:g} ms, thread CPU time, "
            "best of 7 / 3):",
            "",
            "| joints: chain | compiled | Pinocchio engine | ratio | compiled us/step "
            r"| Pinocchio us/step | \|q\| difference |",
            "|---|---|---|---|---|---|---|",
        ]
        for label, r in c["rows"].items():
            out.append(
                f"| {label} | {r['compiled_s'] * 1e3:.1f} ms | {r['pinocchio_s'] * 1e3:.0f} ms "
                f"| **{r['ratio']:.1f}** | {r['compiled_us_per_step']:.2f} "
                f"| {r['pinocchio_us_per_step']:.1f} | {r['max_abs_q_diff_rad']:.1e} |"
            )
        out.append("")
    if "robots" in results:
        out += [
            "| robot (joints) | compiled vs Pinocchio | compiled vs reference | Pinocchio vs "
            r"reference | pd_type max \|e\|, trials 1-5 (rad) |",
            "|---|---|---|---|---|",
        ]
        for name, r in results["robots"]["rows"].items():
            errs = ", ".join(f"{x:.2g}" for x in r["pd_type_max_abs_error_rad"])
            out.append(
                f"| {name} ({r['joints']}) | {r['compiled_vs_pinocchio']:.1e} "
                f"| {r['compiled_vs_reference']:.1e} | {r['pinocchio_vs_reference']:.1e} "
                f"| {errs} |"
            )
        out.append("")
    if "seven" in results:
        s = results["seven"]
        names = [n.replace("_", " ") for n in s["joints"]]
        out += [
            "newton_ilc, 7-joint arm, masses +20 %, max |e| per trial and joint (rad):",
            "",
            "| trial | " + " | ".join(names) + " |",
            "|---" * (len(names) + 1) + "|",
        ]
        for k, row in enumerate(s["max_abs_error_rad"], 1):
            out.append(f"| {k} | " + " | ".join(f"{x:.1e}" for x in row) + " |")
        for r in s["weak"]:
            lim = ", ".join(f"{x:.2f}" for x in r["effort_limit_Nm"])
            stopped = f", stopped: {r['stopped']}" if r["stopped"] else ""
            out += [
                "",
                f"constrained_newton_ilc, {r['duration_s']:g} s at {r['dt_s'] * 1e3:g} ms, "
                f"weak actuators at {r['fraction']:.0%} ({lim} N m){stopped}:",
                "",
                r"| trial | clipped samples | max \|e\| over the joints (rad) |",
                "|---|---|---|",
            ]
            for k, (n, e) in enumerate(
                zip(r["clipped_samples"], r["max_abs_error_rad"], strict=True), 1
            ):
                out.append(f"| {k} | {n} | {max(e):.2e} |")
        out.append("")
    if "rodrigues" in results:
        r = results["rodrigues"]
        out.append(
            f"Rodrigues vs Pinocchio, 7-joint arm, {r['states']} random states: A "
            f"{r['max_abs_A_diff']:.1e}, c {r['max_abs_c_diff']:.1e}, g "
            f"{r['max_abs_g_diff']:.1e}."
        )
    return "\n".join(out)


def main(argv=None) -> int:
    """Run the parts, write the JSON, print the tables.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    """
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", default=str(HERE / "joints.json"), help="output file")
    parser.add_argument("--only", default=",".join(PARTS), help="parts, comma-separated")
    parser.add_argument("--quick", action="store_true", help="tiny sizes (numbers meaningless)")
    args = parser.parse_args(argv)
    parts = [p for p in args.only.split(",") if p]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        print(f"joints.py: unknown part(s) {unknown} (parts: {', '.join(PARTS)})", file=sys.stderr)
        return 2
    bench = {"cost": bench_cost, "robots": bench_robots, "seven": bench_seven,
             "rodrigues": bench_rodrigues}  # fmt: skip
    results, code = {"machine": machine(), "quick": args.quick}, 0
    with interruptible():
        try:
            for part in parts:
                print(f"{part} ...", file=sys.stderr, flush=True)
                start, load = time.perf_counter(), os.getloadavg()[0]
                results[part] = bench[part](args.quick)
                results[part].update(load_average_at_start=load, wall_s=time.perf_counter() - start)
        except Interrupted:  # keep the finished parts
            code = exit_code()
            done = [p for p in parts if p in results]
            print(f"joints.py: interrupted; keeping the finished parts {done}", file=sys.stderr)
    results["machine"]["end_utc"] = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    print(table(results))
    return code


if __name__ == "__main__":
    sys.exit(main())
