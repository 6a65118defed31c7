"""Benchmarks of exo-ilc, each a ratio against a baseline measured in the same process.

    python benchmarks/run.py [--quick] [--json FILE]

Figures (keys of the JSON):

* ``paper_linearized_speedup`` -- the paper scenario on the linearized plant: a plain
  per-sample Python loop of the same law and plant (written below) / exo-ilc. Goal >= 50.
* ``nonlinear_overhead_ratio`` -- the scenario on the nonlinear Pinocchio plant (RK4): exo-ilc
  / a bare loop making the same Pinocchio calls and nothing else. Goal <= 3.
* ``rodrigues_batch_vs_pinocchio`` -- time per state of Pinocchio called state by state
  (mass matrix, Coriolis, gravity) / time per state of the batched Rodrigues model on 1024
  states. Goal >= 1. ``rodrigues_single_vs_pinocchio`` is the same for one state at a time.
* ``scaling`` -- scenario times at dt = 2, 1, 0.5 ms (linear growth expected).

``--quick`` runs everything small (it is part of ``make test`` so this code cannot rot); its
numbers are not meaningful. No figure is asserted: goals are targets, not tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.dynamics.rodrigues import RodriguesModel
from exo_ilc.scenario import load_scenario
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.plants import LinearizedPlant, NonlinearPlant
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
    law = scenario.law()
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
    ref, fb, law = scenario.reference(), scenario.feedback(), scenario.law
    plant = LinearizedPlant(3, scenario.disturbance())
    project = best_of(lambda: run_learning(plant, law(), fb, ref, iterations), repeat)
    base_err = baseline_linearized(scenario, 1)  # warm-up and agreement check
    proj_err = run_learning(plant, law(), fb, ref, 1).records["max_abs_error"][0]
    assert np.allclose(base_err, proj_err, rtol=1e-6), (base_err, proj_err)
    baseline = best_of(lambda: baseline_linearized(scenario, iterations), 1)
    return {"project_s": project, "baseline_s": baseline, "speedup": baseline / project}


def bench_nonlinear(scenario, arm: ArmModel, iterations: int) -> dict:
    ref, fb = scenario.reference(), scenario.feedback()
    plant = NonlinearPlant(arm.with_scaled_masses(1.2), arm, scenario.disturbance())
    start = time.perf_counter()
    run_learning(plant, scenario.law(), fb, ref, iterations)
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

    def pinocchio_loop():
        for q, v in zip(qs, vs, strict=True):
            pin.crba(model, data, q)
            g = pin.computeGeneralizedGravity(model, data, q)
            pin.rnea(model, data, q, v, zero) - g

    def rodrigues_batch():
        rod.terms(qs, vs)  # A, coriolis and gravity of every state, one pass

    def rodrigues_single():
        for q, v in zip(qs[:64], vs[:64], strict=True):
            rod.terms(q, v)

    t_pin = best_of(pinocchio_loop, repeat) / batch
    t_batch = best_of(rodrigues_batch, repeat) / batch
    t_single = best_of(rodrigues_single, repeat) / 64
    return {
        "pinocchio_per_state_s": t_pin,
        "rodrigues_batch_per_state_s": t_batch,
        "rodrigues_single_per_state_s": t_single,
        "batch_ratio": t_pin / t_batch,
        "single_ratio": t_pin / t_single,
    }


def bench_scaling(arm: ArmModel, lin_iter: int, nl_iter: int) -> dict:
    out = {}
    for dt in (2e-3, 1e-3, 5e-4):
        s = load_scenario()
        s.config["run"]["dt"] = dt
        ref, fb = s.reference(), s.feedback()
        lin = LinearizedPlant(3, s.disturbance())
        t_lin = best_of(lambda: run_learning(lin, s.law(), fb, ref, lin_iter), 2)  # noqa: B023
        nl = NonlinearPlant(arm.with_scaled_masses(1.2), arm, s.disturbance())
        start = time.perf_counter()
        run_learning(nl, s.law(), fb, ref, nl_iter)
        t_nl = time.perf_counter() - start
        out[f"{dt * 1e3:g}ms"] = {
            "samples": len(ref.t),
            "linearized_s": t_lin,
            "linearized_iterations": lin_iter,
            "nonlinear_s": t_nl,
            "nonlinear_iterations": nl_iter,
        }
    return out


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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes (CI smoke run)")
    parser.add_argument("--json", default=None, help="write the results to this file")
    args = parser.parse_args(argv)

    quick = args.quick
    scenario = load_scenario()
    if quick:
        scenario.config["run"]["duration"] = 0.2
    arm = ArmModel.load(default_urdf())
    rod = RodriguesModel.from_urdf(default_urdf())
    K = 2 if quick else 100
    results = {
        "quick": quick,
        "machine": machine(),
        "linearized": bench_linearized(scenario, K, 1 if quick else 3),
        "nonlinear": bench_nonlinear(scenario, arm, K),
        "rodrigues": bench_rodrigues(arm, rod, 64 if quick else 1024, 1 if quick else 5),
    }
    if quick:
        results["scaling"] = {}
    else:
        results["scaling"] = bench_scaling(arm, lin_iter=100, nl_iter=10)
    results["paper_linearized_speedup"] = results["linearized"]["speedup"]
    results["nonlinear_overhead_ratio"] = results["nonlinear"]["ratio"]
    results["rodrigues_batch_vs_pinocchio"] = results["rodrigues"]["batch_ratio"]
    results["rodrigues_single_vs_pinocchio"] = results["rodrigues"]["single_ratio"]

    rows = [
        ("paper_linearized_speedup", results["paper_linearized_speedup"], ">= 50"),
        ("nonlinear_overhead_ratio", results["nonlinear_overhead_ratio"], "<= 3"),
        ("rodrigues_batch_vs_pinocchio", results["rodrigues_batch_vs_pinocchio"], ">= 1"),
        ("rodrigues_single_vs_pinocchio", results["rodrigues_single_vs_pinocchio"], "-"),
    ]
    print(f"exo-ilc benchmarks{' (quick: numbers not meaningful)' if quick else ''}")
    print(f"{'figure':34s} {'value':>10s}  goal")
    for name, value, goal in rows:
        print(f"{name:34s} {value:10.2f}  {goal}")
    lin, nl = results["linearized"], results["nonlinear"]
    print(
        f"  linearized: exo-ilc {lin['project_s']:.3f} s, per-sample loop {lin['baseline_s']:.2f} s"
    )
    print(
        f"  nonlinear:  exo-ilc {nl['project_s']:.2f} s, bare Pinocchio loop {nl['bare_s']:.2f} s"
    )
    r = results["rodrigues"]
    print(
        f"  per state: Pinocchio {r['pinocchio_per_state_s'] * 1e6:.2f} us, Rodrigues batch "
        f"{r['rodrigues_batch_per_state_s'] * 1e6:.2f} us, single "
        f"{r['rodrigues_single_per_state_s'] * 1e6:.2f} us"
    )
    for dt, row in results["scaling"].items():
        print(
            f"  scaling dt = {dt}: {row['samples']} samples, "
            f"linearized {row['linearized_s']:.3f} s "
            f"({row['linearized_iterations']} it), nonlinear {row['nonlinear_s']:.2f} s "
            f"({row['nonlinear_iterations']} it)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
