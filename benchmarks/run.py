"""Benchmarks of exo-ilc, each a ratio against a baseline measured in the same process.

    python benchmarks/run.py [--quick] [--json FILE] [--only compiled,batched,...]

Figures (keys of the JSON):

* ``paper_linearized_speedup`` -- the paper scenario on the linearized plant: a plain
  per-sample Python loop of the same law and plant (written below) / exo-ilc. Goal >= 50.
* ``nonlinear_overhead_ratio`` -- the scenario on the nonlinear Pinocchio plant (RK4): exo-ilc
  / a bare loop making the same Pinocchio calls and nothing else. Goal <= 3.
* ``rodrigues_batch_vs_pinocchio`` -- time per state of Pinocchio called state by state
  (mass matrix, Coriolis, gravity) / time per state of the batched Rodrigues terms through the
  compiled kernels (``exo_ilc.dynamics.compiled.generic.terms_batch``) on 1024 states. Goal >= 1.
  ``rodrigues_single_vs_pinocchio`` is the same for one state per call; the NumPy
  ``RodriguesModel`` figures stay in the JSON for comparison.
* ``nonlinear_compiled_speedup`` -- time in the plant, Pinocchio engine / compiled engine,
  100-iteration paper run (nonlinear plant, patient masses x 1.2), compilation excluded.
  Goal >= 20. ``nonlinear_agreement_rad`` is the largest |q| difference between the two
  engines over all iterations of 100-iteration runs on the paper arm and on mass- and
  length-mismatched arms (x 1.2), with and without saturation (limits 4.0/3.5/1.1 N m).
* ``batched_patient_speedup`` -- 64 compiled trials one after another / one batched call of
  the same 64 trials (64 different patients), parallel over the cores. Goal >= 1.6 on 2 cores.
  ``parallel_capacity`` (2 threads / 1 thread of a pure compute kernel, same process, same
  moment: 2 = two free cores) is the ceiling of that figure at the time of the run.
* ``compile_seconds`` -- first-call compile time of the kernels (trial, batch, terms) with an
  empty numba cache, in a fresh process. Reported.
* ``scaling`` -- scenario times at dt = 2, 1, 0.5 ms (linear growth expected; the nonlinear
  plant with the Pinocchio engine, as ``nonlinear_overhead_ratio``).

``--quick`` runs everything small (it is part of ``make test`` so this code cannot rot); its
numbers are not meaningful. No figure is asserted: goals are targets, not tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

from exo_ilc.arm import paper_arm
from exo_ilc.config.scenario import load_scenario
from exo_ilc.dynamics import compiled
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.dynamics.rodrigues import RodriguesModel
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.linearized import LinearizedPlant
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.urdf import default_urdf


def best_of(fn, repeat: int) -> float:
    """Smallest wall-clock time of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


# ----------------------------------------------------------------------------- baselines
def baseline_linearized(scenario, iterations: int) -> np.ndarray:
    """The paper's law and the linearized plant, one sample at a time in plain Python.

    Same semantics as exo-ilc's default options: sampled-data PD with ZOH, exact double
    integrator step, base = total input, integral (trapezoid) error sums, edd from the
    plant, sign dead band. Returns the max |e| of the last iteration.
    """
    ref = scenario.reference()
    law = scenario.paper_law()
    eta = scenario.disturbance()(ref.t)
    kp, kv = scenario.feedback().kp.tolist(), scenario.feedback().kv.tolist()
    N, n, dt = len(ref.t), ref.n, ref.dt
    qr, qdr, qddr = ref.q.tolist(), ref.qd.tolist(), ref.qdd.tolist()
    eta = eta.tolist()
    tol = law.options.sign_deadband
    u_ff = [[0.0] * n for _ in range(N)]
    last = None
    for _ in range(iterations):
        q = list(qr[0])
        qd = list(qdr[0])
        e = [[0.0] * n for _ in range(N)]
        ed = [[0.0] * n for _ in range(N)]
        edd = [[0.0] * n for _ in range(N)]
        u = [[0.0] * n for _ in range(N)]
        for k in range(N):
            for j in range(n):
                ej, edj = qr[k][j] - q[j], qdr[k][j] - qd[j]
                uj = u_ff[k][j] + kp[j] * ej + kv[j] * edj
                a = uj + eta[k][j]
                e[k][j], ed[k][j], edd[k][j], u[k][j] = ej, edj, qddr[k][j] - a, uj
                q[j] += dt * qd[j] + 0.5 * dt * dt * a
                qd[j] += dt * a
        new = [[0.0] * n for _ in range(N)]
        for j in range(n):
            sums = []
            for sig in (e, ed, edd):
                s = 0.0
                for k in range(N - 1):
                    s += 0.5 * dt * (sig[k][j] + sig[k + 1][j])
                sums.append(abs(s))
            m = float(law.M[j](np.array(sums[0])))
            m1 = float(law.M1[j](np.array(sums[1])))
            m2 = float(law.M2[j](np.array(sums[2])))
            for k in range(N):
                step = 0.0
                for sig, gain in ((e, m), (ed, m1), (edd, m2)):
                    x = sig[k][j]
                    if x > tol:
                        step += gain
                    elif x < -tol:
                        step -= gain
                new[k][j] = u[k][j] + step
        u_ff = new
        last = np.abs(np.array(e)).max(axis=0)
    return last


def bare_pinocchio_loop(arm: ArmModel, steps: int) -> None:
    """The Pinocchio calls of the nonlinear plant (4 RK4 stages of RNEA + ABA per step)."""
    model, data = arm.model, arm.model.createData()
    data2 = arm.model.createData()
    q, v, u = np.full(3, 0.3), np.full(3, 0.1), np.full(3, 0.2)
    rnea, aba = pin.rnea, pin.aba
    for _ in range(steps):
        aba(model, data2, q, v, rnea(model, data, q, v, u))
        aba(model, data2, q, v, rnea(model, data, q, v, u))
        aba(model, data2, q, v, rnea(model, data, q, v, u))
        aba(model, data2, q, v, rnea(model, data, q, v, u))


# ----------------------------------------------------------------------------- figures
def bench_linearized(scenario, iterations: int, repeat: int) -> dict:
    ref, fb, law = scenario.reference(), scenario.feedback(), scenario.paper_law
    plant = LinearizedPlant(3, scenario.disturbance())
    project = best_of(lambda: run_learning(plant, law(), fb, ref, iterations), repeat)
    base_err = baseline_linearized(scenario, 1)  # warm-up and agreement check
    proj_err = run_learning(plant, law(), fb, ref, 1).records["max_abs_error"][0]
    assert np.allclose(base_err, proj_err, rtol=1e-6), (base_err, proj_err)
    baseline = best_of(lambda: baseline_linearized(scenario, iterations), 1)
    return {"project_s": project, "baseline_s": baseline, "speedup": baseline / project}


def bench_nonlinear(scenario, arm: ArmModel, iterations: int) -> dict:
    ref, fb = scenario.reference(), scenario.feedback()
    plant = NonlinearPlant(
        arm.with_scaled_masses(1.2), arm, scenario.disturbance(), engine="pinocchio"
    )
    start = time.perf_counter()
    run_learning(plant, scenario.paper_law(), fb, ref, iterations)
    project = time.perf_counter() - start
    steps = iterations * len(ref.t)
    bare = best_of(lambda: bare_pinocchio_loop(arm, steps), 1)
    return {"project_s": project, "bare_s": bare, "ratio": project / bare}


def bench_rodrigues(arm: ArmModel, rod: RodriguesModel, batch: int, repeat: int) -> dict:
    rng = np.random.default_rng(0)
    qs = rng.uniform(-np.pi, np.pi, (batch, 3))
    vs = rng.normal(size=(batch, 3))
    model, data = arm.model, arm.model.createData()
    zero = np.zeros(3)
    packed = compiled.pack_model(arm)
    compiled.terms_batch(packed, qs[:2], vs[:2])  # compile (or load the cache) first

    def pinocchio_loop():
        for q, v in zip(qs, vs, strict=True):
            pin.crba(model, data, q)
            g = pin.computeGeneralizedGravity(model, data, q)
            pin.rnea(model, data, q, v, zero) - g

    def compiled_batch():
        compiled.terms_batch(packed, qs, vs)  # A, c and g of every state, parallel over B

    def compiled_single():
        for q, v in zip(qs[:256], vs[:256], strict=True):
            compiled.terms(packed, q, v)

    def numpy_batch():
        rod.terms(qs, vs)

    t_pin = best_of(pinocchio_loop, repeat) / batch
    t_batch = best_of(compiled_batch, repeat) / batch
    t_single = best_of(compiled_single, repeat) / min(batch, 256)
    t_numpy = best_of(numpy_batch, repeat) / batch
    return {
        "pinocchio_per_state_s": t_pin,
        "compiled_batch_per_state_s": t_batch,
        "compiled_single_per_state_s": t_single,
        "numpy_rodrigues_batch_per_state_s": t_numpy,
        "batch_ratio": t_pin / t_batch,
        "single_ratio": t_pin / t_single,
        "numpy_batch_ratio": t_pin / t_numpy,
    }


class _TimedPlant:
    """A plant whose ``run_trial`` adds its wall-clock time to ``seconds``."""

    def __init__(self, plant):
        self._plant, self.seconds = plant, 0.0

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def run_trial(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self._plant.run_trial(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - start


WEAK_LIMITS = np.array([4.0, 3.5, 1.1])  # N m: below what the paper motion needs


def _nonlinear_run(scenario, patient, nominal, engine, iterations, saturate=False, keep=()):
    plant = _TimedPlant(
        NonlinearPlant(
            patient,
            nominal,
            scenario.disturbance(),
            saturate=saturate,
            effort_limit=WEAK_LIMITS if saturate else None,
            engine=engine,
        )
    )
    ref, fb = scenario.reference(), scenario.feedback()
    start = time.perf_counter()
    run = run_learning(plant, scenario.paper_law(), fb, ref, iterations, keep=keep)
    return run, plant.seconds, time.perf_counter() - start


def bench_compiled(scenario, iterations: int, agreement_iterations: int) -> dict:
    nominal = ArmModel.from_parameters(paper_arm())
    patient = ArmModel.from_parameters(paper_arm().scaled(mass_factor=1.2))
    _nonlinear_run(scenario, patient, nominal, "compiled", 1)  # compile / load the cache
    keep = range(1, iterations + 1)
    fast, fast_plant, fast_total = _nonlinear_run(
        scenario, patient, nominal, "compiled", iterations, keep=keep
    )
    ref, ref_plant, ref_total = _nonlinear_run(
        scenario, patient, nominal, "pinocchio", iterations, keep=keep
    )
    paper_diff = max(np.abs(fast.trials[k].q - ref.trials[k].q).max() for k in keep)
    # Agreement over whole learning runs: paper arm, mass and length mismatch, +- saturation.
    arms = {
        "paper": nominal,
        "mass_x1.2": patient,
        "length_x1.2": ArmModel.from_parameters(paper_arm().scaled(length_factor=1.2)),
    }
    agreement = {}
    K = agreement_iterations
    keep = range(1, K + 1)
    for name, arm in arms.items():
        for saturate in (False, True):
            a = _nonlinear_run(scenario, arm, nominal, "compiled", K, saturate, keep)[0]
            b = _nonlinear_run(scenario, arm, nominal, "pinocchio", K, saturate, keep)[0]
            agreement[f"{name}{'_saturated' if saturate else ''}"] = {
                "iterations": min(a.iterations, b.iterations),
                "max_abs_q_diff_rad": max(
                    float(np.abs(a.trials[k].q - b.trials[k].q).max()) for k in keep
                ),
                "saturated_samples": int(b.saturated_samples.sum()),
                "saturated_samples_equal": bool(
                    np.array_equal(a.saturated_samples, b.saturated_samples)
                ),
            }
    return {
        "iterations": iterations,
        "compiled_plant_s": fast_plant,
        "pinocchio_plant_s": ref_plant,
        "compiled_run_s": fast_total,
        "pinocchio_run_s": ref_total,
        "plant_speedup": ref_plant / fast_plant,
        "run_speedup": ref_total / fast_total,
        "paper_run_max_abs_q_diff_rad": float(paper_diff),
        "agreement_iterations": K,
        "agreement": agreement,
        "max_abs_q_diff_rad": max(x["max_abs_q_diff_rad"] for x in agreement.values()),
    }


def bench_batched(scenario, batch: int, repeat: int) -> dict:
    ref, fb = scenario.reference(), scenario.feedback()
    nominal = ArmModel.from_parameters(paper_arm())
    rng = np.random.default_rng(1)
    factors = rng.uniform(0.8, 1.25, (batch, 2))
    patients = [
        ArmModel.from_parameters(paper_arm().scaled(mass_factor=m, length_factor=s))
        for m, s in factors
    ]
    plants = [NonlinearPlant(p, nominal, scenario.disturbance()) for p in patients]
    u_ff = np.zeros((batch, *ref.q.shape))
    plants[0].run_batch(u_ff[:2], ref, fb, patients=patients[:2])  # compile / load the cache
    plants[0].run_trial(u_ff[0], ref, fb)

    def singles():
        for p, u in zip(plants, u_ff, strict=True):
            p.run_trial(u, ref, fb)

    def batched():
        plants[0].run_batch(u_ff, ref, fb, patients=patients)

    def batched_one_thread():
        plants[0].run_batch(u_ff, ref, fb, patients=patients, parallel=False)

    t_single, t_batch, t_serial = (
        best_of(singles, repeat),
        best_of(batched, repeat),
        best_of(batched_one_thread, repeat),
    )
    return {
        "batch": batch,
        "singles_s": t_single,
        "batched_s": t_batch,
        "batched_one_thread_s": t_serial,
        "speedup": t_single / t_batch,
        "parallel_capacity": parallel_capacity(),
        "per_trial_single_s": t_single / batch,
        "per_trial_batched_s": t_batch / batch,
    }


@njit(nogil=True, cache=True)
def _burn(n):
    x = 0.0
    for k in range(n):
        x = math.sin(x + k)
    return x


def parallel_capacity(work: int = 2_000_000, repeat: int = 3) -> float:
    """How many cores this process really gets: work done by 2 threads / by 1, same time.

    Two threads each running a pure compute kernel (GIL released) against one thread running
    it once; 2.0 means two free cores. The kernel scheduler shares the CPU between sessions
    (Linux autogroups), so on a busy machine a process's threads share its session's share
    and this falls towards 1: the ceiling of any parallel speedup measured at that moment.
    """
    from concurrent.futures import ThreadPoolExecutor

    _burn(10)
    one = best_of(lambda: _burn(work), repeat)
    with ThreadPoolExecutor(2) as pool:

        def two():
            for f in [pool.submit(_burn, work) for _ in range(2)]:
                f.result()

        both = best_of(two, repeat)
    return 2 * one / both


_COMPILE_PROBE = """
import json, time
import numpy as np
from exo_ilc.arm import paper_arm
from exo_ilc.dynamics import compiled
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.config.scenario import load_scenario
from exo_ilc.sim.nonlinear import NonlinearPlant

s = load_scenario()
s.config["run"]["duration"] = 0.2
ref, fb = s.reference(), s.feedback()
nominal = ArmModel.from_parameters(paper_arm())
patient = ArmModel.from_parameters(paper_arm().scaled(mass_factor=1.2))
plant = NonlinearPlant(patient, nominal, s.disturbance())
u = np.zeros_like(ref.q)
out = {}
calls = {
    "trial": lambda: plant.run_trial(u, ref, fb),
    "batch": lambda: plant.run_batch(u[None], ref, fb),
    "terms": lambda: compiled.terms_batch(compiled.pack_model(nominal), ref.q, ref.qd),
}
for name in PARTS:
    call = calls[name]
    t0 = time.perf_counter()
    call()
    t1 = time.perf_counter()
    call()
    out[name] = (t1 - t0) - (time.perf_counter() - t1)
print(json.dumps(out))
"""


def bench_compile(parts=("trial", "batch", "terms")) -> dict:
    """First-call compile time in a fresh process with an empty numba cache.

    Each part's figure is its first call minus its second (the run itself).
    """
    with tempfile.TemporaryDirectory(prefix="exo_ilc_numba_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", f"PARTS = {list(parts)!r}\n" + _COMPILE_PROBE],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
    parts = json.loads(out.stdout.strip().splitlines()[-1])
    return {"parts_s": parts, "total_s": sum(parts.values())}


def bench_scaling(arm: ArmModel, lin_iter: int, nl_iter: int) -> dict:
    out = {}
    for dt in (2e-3, 1e-3, 5e-4):
        s = load_scenario()
        s.config["run"]["dt"] = dt
        ref, fb = s.reference(), s.feedback()
        lin = LinearizedPlant(3, s.disturbance())
        t_lin = best_of(lambda: run_learning(lin, s.paper_law(), fb, ref, lin_iter), 2)  # noqa: B023
        nl = NonlinearPlant(arm.with_scaled_masses(1.2), arm, s.disturbance(), engine="pinocchio")
        start = time.perf_counter()
        run_learning(nl, s.paper_law(), fb, ref, nl_iter)
        t_nl = time.perf_counter() - start
        out[f"{dt * 1e3:g}ms"] = {
            "samples": len(ref.t),
            "linearized_s": t_lin,
            "linearized_iterations": lin_iter,
            "nonlinear_s": t_nl,
            "nonlinear_iterations": nl_iter,
        }
    return out


def dump_jax_inputs(path: str) -> None:
    """The paper trial's inputs (packed models, w, eta, gains) for benchmarks/jax_trial.py."""
    s = load_scenario()
    ref, fb = s.reference(), s.feedback()
    nominal = compiled.pack_model(ArmModel.from_parameters(paper_arm()))
    patient = compiled.pack_model(ArmModel.from_parameters(paper_arm().scaled(mass_factor=1.2)))
    eta = s.disturbance()(ref.t)
    w = fb.kp * ref.q + fb.kv * ref.qd
    args = (w, fb.kp, fb.kv, eta, None, None, ref.q[0], ref.qd[0], ref.dt, 1e3, 1e4)
    out = compiled.trial(nominal, patient, *args)
    np.savez(path, Fn=nominal[0], Gn=nominal[1], Fp=patient[0], Gp=patient[1], w=w, eta=eta,
             kp=fb.kp, kv=fb.kv, q0=ref.q[0], qd0=ref.qd[0], dt=ref.dt, Q=out[0])  # fmt: skip


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "platform": platform.platform(),
    }


#: The parts of a run (``--only``), in the order they run.
PARTS = ("linearized", "nonlinear", "rodrigues", "compiled", "batched", "compile", "scaling",
         "cohort")  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes (CI smoke run)")
    parser.add_argument("--json", default=None, help="write the results to this file")
    parser.add_argument(
        "--jax-inputs", default=None, help="only write the inputs of benchmarks/jax_trial.py"
    )
    parser.add_argument(
        "--only",
        default=None,
        help=f"comma-separated parts to run (default all): {','.join(PARTS)}",
    )
    args = parser.parse_args(argv)
    if args.jax_inputs:
        dump_jax_inputs(args.jax_inputs)
        return 0

    quick = args.quick
    only = PARTS if args.only is None else tuple(x.strip() for x in args.only.split(","))
    unknown = sorted(set(only) - set(PARTS))
    if unknown:
        parser.error(f"--only: unknown part(s) {unknown}; parts are {list(PARTS)}")
    scenario = load_scenario()
    if quick:
        scenario.config["run"]["duration"] = 0.2
    arm = ArmModel.load(default_urdf())
    K = 2 if quick else 100
    runs = {
        "linearized": lambda: bench_linearized(scenario, K, 1 if quick else 3),
        "nonlinear": lambda: bench_nonlinear(scenario, arm, K),
        "rodrigues": lambda: bench_rodrigues(
            arm, RodriguesModel.from_urdf(default_urdf()), 64 if quick else 1024, 1 if quick else 5
        ),
        "compiled": lambda: bench_compiled(scenario, K, 2 if quick else 100),
        "batched": lambda: bench_batched(scenario, 4 if quick else 64, 1 if quick else 3),
        "compile": lambda: bench_compile(("terms",) if quick else ("trial", "batch", "terms")),
        "scaling": lambda: {} if quick else bench_scaling(arm, lin_iter=100, nl_iter=10),
    }
    results = {"quick": quick, "machine": machine(), "parts": list(only), "load_average": {}}
    for part, run in runs.items():
        if part in only:
            results["load_average"][f"{part}_start"] = os.getloadavg()[0]
            results[part] = run()
    results["load_average"]["end"] = os.getloadavg()[0]
    keys = [
        ("paper_linearized_speedup", "linearized", "speedup", ">= 50"),
        ("nonlinear_overhead_ratio", "nonlinear", "ratio", "<= 3"),
        ("rodrigues_batch_vs_pinocchio", "rodrigues", "batch_ratio", ">= 1"),
        ("rodrigues_single_vs_pinocchio", "rodrigues", "single_ratio", "-"),
        ("nonlinear_compiled_speedup", "compiled", "plant_speedup", ">= 20"),
        ("nonlinear_agreement_rad", "compiled", "max_abs_q_diff_rad", "<= 1e-9"),
        ("batched_patient_speedup", "batched", "speedup", ">= 1.6"),
        ("parallel_capacity", "batched", "parallel_capacity", "(2 = two free cores)"),
        ("compile_seconds", "compile", "total_s", "reported"),
    ]
    rows = []
    for key, part, field, goal in keys:
        if part in results:
            results[key] = results[part][field]
            rows.append((key, results[key], goal))
    print(f"exo-ilc benchmarks{' (quick: numbers not meaningful)' if quick else ''}")
    print(f"{'figure':34s} {'value':>10s}  goal")
    for name, value, goal in rows:
        print(f"{name:34s} {value:10.3g}  {goal}")
    if "linearized" in results:
        lin = results["linearized"]
        print(
            f"  linearized: exo-ilc {lin['project_s']:.3f} s, per-sample loop "
            f"{lin['baseline_s']:.2f} s"
        )
    if "nonlinear" in results:
        nl = results["nonlinear"]
        print(
            f"  nonlinear:  exo-ilc {nl['project_s']:.2f} s, bare Pinocchio loop "
            f"{nl['bare_s']:.2f} s"
        )
    if "rodrigues" in results:
        r = results["rodrigues"]
        print(
            f"  per state: Pinocchio {r['pinocchio_per_state_s'] * 1e6:.2f} us, compiled batch "
            f"{r['compiled_batch_per_state_s'] * 1e6:.3f} us, single "
            f"{r['compiled_single_per_state_s'] * 1e6:.2f} us, NumPy Rodrigues batch "
            f"{r['numpy_rodrigues_batch_per_state_s'] * 1e6:.2f} us"
        )
    if "compiled" in results:
        c = results["compiled"]
        print(
            f"  compiled engine: plant {c['compiled_plant_s']:.2f} s vs Pinocchio "
            f"{c['pinocchio_plant_s']:.2f} s; whole run {c['compiled_run_s']:.2f} s vs "
            f"{c['pinocchio_run_s']:.2f} s; agreement {c['max_abs_q_diff_rad']:.1e} rad over "
            f"{c['agreement_iterations']} iterations"
        )
    if "batched" in results:
        b = results["batched"]
        print(
            f"  batched: {b['batch']} trials one by one {b['singles_s']:.2f} s, one call "
            f"{b['batched_s']:.2f} s (one thread {b['batched_one_thread_s']:.2f} s)"
        )
    if "compile" in results:
        print(f"  compile: {results['compile']['parts_s']}")
    for dt, row in results.get("scaling", {}).items():
        print(
            f"  scaling dt = {dt}: {row['samples']} samples, "
            f"linearized {row['linearized_s']:.3f} s "
            f"({row['linearized_iterations']} it), nonlinear {row['nonlinear_s']:.2f} s "
            f"({row['nonlinear_iterations']} it)"
        )
    if "cohort" in only:
        from cohort_bench import bench_cohort, print_cohort  # beside this file

        results["cohort"] = bench_cohort(quick)
        results.update(
            {k: v for k, v in results["cohort"].items() if k.startswith(("cohort_", "dask_"))}
        )
        print_cohort(results["cohort"])
    print(f"  load average: {results['load_average']}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
