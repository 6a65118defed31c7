"""Measurements behind docs/weak-patients.md: windup, constrained ILC, best feasible, drift.

Long runs, kept out of the tests. Writes JSON and CSV into the folder given::

    PYTHONPATH=src python benchmarks/constraints.py windup OUT [MODE [LAWS [ITERATIONS]]]
    PYTHONPATH=src python benchmarks/constraints.py best OUT        # best feasible error
    PYTHONPATH=src python benchmarks/constraints.py drift OUT       # paper's law, 3000 trials
    PYTHONPATH=src python benchmarks/constraints.py solvers OUT     # OSQP vs scipy
    PYTHONPATH=src python benchmarks/constraints.py figure OUT [ITERATIONS]
    PYTHONPATH=src python benchmarks/constraints.py tables OUT PROJECT_CSV OFF_CSV [BEFORE_JSON]

``tables`` writes docs/weak-patients.md's two comparison tables (markdown) from the
compare_iterations CSVs of a ``windup ... project`` and a ``windup ... off`` run (several
CSVs of one mode joined with commas); BEFORE_JSON, optional, holds the numbers of a
projection-only anti-windup (peak |u_ff| per trial and RMS error per trial by
``law/scenario``) for the columns that compare against it.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

SCEN = ("weak_actuators", "weak_mismatch", "fatigue")


def windup(
    out: Path, mode: str = "project", laws: str = "", iterations: str = "50", scenarios: str = ""
):
    """Laws on the three weak scenarios with anti-windup ``mode`` ("project": the default,
    "off": today's laws, "freeze"); ``laws`` comma-separated (default all but the
    constrained one). Writes compare_<mode>.csv, compare_iterations_<mode>.csv and
    windup_<mode>.json, case by case."""
    from exo_ilc.control.registry import LAWS
    from exo_ilc.io import atomic_write_bytes
    from exo_ilc.studies.cases import run_case
    from exo_ilc.studies.compare import compare_csv, compare_iterations_csv

    names = laws.split(",") if laws else [x for x in LAWS if x != "constrained_norm_optimal"]
    summary, done = {}, []
    tag = mode + ("_" + laws.replace(",", "_") if laws else "")
    tag += "_" + scenarios.replace(",", "_") if scenarios else ""
    for sc in scenarios.split(",") if scenarios else SCEN:
        for law in names:
            t = time.time()
            r = run_case(law, sc, int(iterations), override={"nonlinear": {"anti_windup": mode}})
            done.append(r)
            if not r.run.iterations:
                summary[f"{mode}/{law}/{sc}"] = {"iterations": 0, "stopped": r.run.stopped}
                continue
            ff = r.run.records["peak_abs_feedforward"]
            rms = np.sqrt((r.run.records["rms_error"] ** 2).mean(axis=1))
            summary[f"{mode}/{law}/{sc}"] = {
                "iterations": r.run.iterations,
                "stopped": r.run.stopped,
                "ff_max_1_10": ff[:10].max(axis=0).tolist(),
                "ff_at_end": ff[-1].tolist(),
                "grows": bool(np.any(ff[-1] > 1.05 * ff[:10].max(axis=0))),
                "rms_error": rms.tolist(),
                "max_abs_error_final": r.run.records["max_abs_error"][-1].tolist(),
                "saturated_final": r.run.records["saturated_samples"][-1].tolist(),
                "seconds": time.time() - t,
            }
            print(tag, law, sc, round(time.time() - t), "s", flush=True)
            atomic_write_bytes(out / f"windup_{tag}.json", json.dumps(summary, indent=1).encode())
            atomic_write_bytes(out / f"compare_{tag}.csv", compare_csv(done, 1e-3).encode())
            atomic_write_bytes(
                out / f"compare_iterations_{tag}.csv", compare_iterations_csv(done).encode()
            )


def best(out: Path, iterations: int = 10):
    """Best feasible error on weak_actuators: sequential QP on the model, margin 1."""
    import tempfile

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.control.constrained import ConstrainedNormOptimal
    from exo_ilc.io import atomic_write_bytes
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.setup import build_arms, build_plant
    from exo_ilc.sim.torque_map import ComputedTorqueMap

    result = {}
    for name in ("weak_actuators",):
        sc = case_scenario(load_scenario(), name)
        ref, fb = sc.reference(), sc.feedback()
        with tempfile.TemporaryDirectory() as tmp:
            arms = build_arms(sc, tmp)
            plant = build_plant(sc, "nonlinear", arms)
            tmap = ComputedTorqueMap(arms.nominal, plant.effort_limit)
            law = ConstrainedNormOptimal(fb, ref.dt, len(ref.t), tmap, r=1e-7, margin=1.0)
            law.qp._osqp.update_settings(eps_abs=1e-5, eps_rel=1e-4, max_iter=100000)
            run = run_learning(plant, law, fb, ref, iterations)
        rms = np.sqrt((run.records["rms_error"] ** 2).mean(axis=1))
        result[name] = {
            "rms_error": rms.tolist(),
            "best_rms_error": float(rms.min()),
            "max_abs_error_at_best": run.records["max_abs_error"][int(rms.argmin())].tolist(),
            "saturated": run.records["saturated_samples"].sum(axis=1).tolist(),
        }
        print(name, result[name]["best_rms_error"], flush=True)
    atomic_write_bytes(out / "best_feasible.json", json.dumps(result, indent=1).encode())


def drift(out: Path, iterations: int = 3000):
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.control.wrappers import Forgetting
    from exo_ilc.io import atomic_write_bytes
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.setup import build_plant

    sc = load_scenario()
    ref, fb = sc.reference(), sc.feedback()
    plant = build_plant(sc, "linearized")
    result = {}
    for label, law in (
        ("paper", sc.paper_law()),
        ("forgetting_0.05_20Hz", Forgetting(sc.paper_law(), 0.05, 20.0)),
        ("forgetting_0.1_20Hz", Forgetting(sc.paper_law(), 0.1, 20.0)),
        ("leakage_0.01", Forgetting(sc.paper_law(), 0.01, mode="all")),
    ):
        run = run_learning(plant, law, fb, ref, iterations)
        ff = run.records["peak_abs_feedforward"]
        me = run.records["max_abs_error"]
        result[label] = {
            "stopped": run.stopped,
            "iterations": run.iterations,
            "ff_at_100": ff[99].tolist(),
            "ff_max_after_100": ff[99:].max(axis=0).tolist(),
            "ratio": (ff[99:].max(axis=0) / ff[99]).tolist(),
            "max_abs_error_at_100": me[99].tolist(),
            "max_abs_error_final": me[-1].tolist(),
            "first_within_1mm": run.first_within(1e-3),
            "ff_every_100": ff[::100].tolist(),
        }
        print(label, result[label]["stopped"], result[label]["ratio"], flush=True)
    atomic_write_bytes(out / "drift.json", json.dumps(result, indent=1).encode())


def solvers(out: Path):
    """One constrained update on a shortened weak_actuators trial: OSQP vs scipy trust-constr.

    Same QP data (``LiftedQP.matrices``); scipy gets the sparse Hessian and the sparse
    constraint matrix as a ``LinearConstraint``.
    """
    import tempfile

    from scipy.optimize import LinearConstraint, minimize

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.control.qp import LiftedQP
    from exo_ilc.io import atomic_write_bytes
    from exo_ilc.sim.setup import build_arms, build_plant
    from exo_ilc.sim.torque_map import ComputedTorqueMap

    result = {}
    for dt in (0.02, 0.01):
        base = load_scenario()
        base.config["run"]["dt"] = dt
        sc = case_scenario(base, "weak_actuators")
        ref, fb = sc.reference(), sc.feedback()
        with tempfile.TemporaryDirectory() as tmp:
            arms = build_arms(sc, tmp)
            plant = build_plant(sc, "nonlinear", arms)
            trial = plant.run_trial(np.zeros_like(ref.q), ref, fb).data
        tmap = ComputedTorqueMap(arms.nominal, plant.effort_limit)(trial)
        N = len(ref.t)
        qp = LiftedQP(fb, dt, N)
        t0 = time.perf_counter()
        du, info = qp.solve(trial.e, trial.u, tmap, 0.98)
        t_osqp = time.perf_counter() - t0
        P, p, A, lo, hi, _ = qp.matrices(trial.e, trial.u, tmap, 0.98)
        x = info["x"]
        obj_osqp = 0.5 * x @ (P @ x) + p @ x
        t0 = time.perf_counter()
        res = minimize(
            lambda z, P=P, p=p: 0.5 * z @ (P @ z) + p @ z,
            np.zeros(qp.nv),
            jac=lambda z, P=P, p=p: P @ z + p,
            hess=lambda z, P=P: P,
            method="trust-constr",
            constraints=[LinearConstraint(A, lo, hi)],
            options={"maxiter": 3000, "gtol": 1e-8, "xtol": 1e-10},
        )
        t_scipy = time.perf_counter() - t0
        viol = float(np.maximum(np.maximum(A @ res.x - hi, lo - A @ res.x), 0).max())
        result[f"N={N}"] = {
            "osqp_seconds": t_osqp,
            "osqp_objective": float(obj_osqp),
            "osqp_iterations": int(info["iterations"]),
            "scipy_trust_constr_seconds": t_scipy,
            "scipy_objective": float(res.fun),
            "scipy_status": int(res.status),
            "scipy_iterations": int(res.nit),
            "scipy_max_violation": viol,
        }
        print(N, result[f"N={N}"], flush=True)
    atomic_write_bytes(out / "solvers.json", json.dumps(result, indent=1).encode())


def figure(out: Path, iterations: str = "50"):
    """docs/img/weak_patients_feedforward.png: the torque the learned input commands,
    ``Â (u_ff + u_fb) + n̂``, against the limits, at trials 1, 10 and 50 on weak_actuators
    (pd_type without anti-windup, with it, and the constrained law), and the peak |u_ff|
    per trial."""
    import tempfile

    from matplotlib.figure import Figure

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.report.figures import save_figure
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.setup import build_arms, build_plant
    from exo_ilc.sim.setup import scenario_law as build_law
    from exo_ilc.sim.torque_map import ComputedTorqueMap, torque_providers

    sc = case_scenario(load_scenario(), "weak_actuators")
    ref = sc.reference()
    iterations = int(iterations)
    keep = (1, 10, iterations)
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        arms = build_arms(sc, tmp)
        for label, name, mode in (
            ("pd_type, no anti-windup", "pd_type", "off"),
            ("pd_type, anti-windup (project)", "pd_type", "project"),
            ("constrained_norm_optimal", "constrained_norm_optimal", None),
        ):
            plant = build_plant(sc, "nonlinear", arms)
            wound = (
                sc if mode is None else sc.overridden({"nonlinear": {"anti_windup": mode}}, "mode")
            )
            law, fb = build_law(wound, name, {}, torque_providers(arms, plant))
            runs[label] = run_learning(plant, law, fb, ref, iterations, keep=keep)
        tmap = ComputedTorqueMap(arms.nominal, plant.effort_limit, state_derivatives=False)
        limit = plant.effort_limit
        fig = Figure(figsize=(13, 10), layout="constrained")
        axes = fig.subplots(4, 3, sharex="row")
        names = arms.nominal.joint_names
        for c, (label, run) in enumerate(runs.items()):
            for j in range(3):
                ax = axes[j, c]
                for k, style in zip(keep, ("-", "--", "-"), strict=True):
                    tr = run.trials[k]
                    tau = tmap(tr).torque(tr.u)
                    ax.plot(ref.t, tau[:, j], style, lw=1, label=f"trial {k}")
                ax.axhline(limit[j], color="k", ls=":", lw=1)
                ax.axhline(-limit[j], color="k", ls=":", lw=1, label="limit")
                ax.set_ylim(-3 * limit[j], 3 * limit[j])
                if c == 0:
                    ax.set_ylabel(f"{names[j]}\ncommanded torque (N m)")
                if j == 0:
                    ax.set_title(label, fontsize=10)
            axes[0, c].legend(fontsize=7, loc="upper left")
            ff = run.records["peak_abs_feedforward"]
            ax = axes[3, c]
            for j in range(3):
                ax.semilogy(np.arange(1, run.iterations + 1), ff[:, j], label=names[j])
            ax.set_xlabel("trial")
            if c == 0:
                ax.set_ylabel("peak |u_ff| (rad/s^2)")
            ax.legend(fontsize=7)
        for ax in axes[2]:
            ax.set_xlabel("t (s)")
    fig.suptitle("weak_actuators: the learned input's commanded torque against the limits")
    save_figure(fig, out / "weak_patients_feedforward", formats=("png",))


def figure_csv(out: Path, *csv_files: str):
    """docs/img/weak_patients_feedforward.png from compare_iterations CSVs (cheap): peak
    |u_ff| per trial on weak_actuators, without anti-windup, with it and the constrained law,
    against the feedforward the limits allow along the reference,
    ``(|Â(q_d)^-1| (limit + |n̂(q_d, qd_d)|))_j`` at its largest."""
    import csv
    import tempfile

    from matplotlib.figure import Figure

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.report.figures import save_figure
    from exo_ilc.sim.setup import build_arms
    from exo_ilc.sim.torque_map import torque_map_along

    series = {}
    for f in csv_files:
        mode = "off" if "/compare_iterations_off" in f else "anti-windup"
        for row in csv.DictReader(open(f)):
            if row["scenario"] != "weak_actuators":
                continue
            label = (
                row["law"]
                if row["law"] == "constrained_norm_optimal"
                else (f"{row['law']} ({mode})")
            )
            key = (label, int(row["joint"]))
            series.setdefault(key, []).append(float(row["peak_abs_feedforward"]))
    sc = case_scenario(load_scenario(), "weak_actuators")
    ref = sc.reference()
    limit = np.asarray(sc.config["nonlinear"]["effort_limit"], float)
    with tempfile.TemporaryDirectory() as tmp:
        arms = build_arms(sc, tmp)
        tm = torque_map_along(arms.nominal, ref.q, ref.qd, limit)
    inv = np.abs(np.linalg.inv(tm.A))
    allow = np.einsum("kij,kj->ki", inv, limit + np.abs(tm.c)).max(axis=0)
    names = arms.nominal.joint_names
    fig = Figure(figsize=(13, 4.2), layout="constrained")
    axes = fig.subplots(1, 3)
    labels = sorted({k[0] for k in series})
    for j, ax in enumerate(axes):
        for label in labels:
            y = series.get((label, j + 1))
            if y:
                ls = "--" if "(off)" in label else "-"
                ax.semilogy(np.arange(1, len(y) + 1), y, ls, lw=1.2, label=label)
        ax.axhline(allow[j], color="k", ls=":", lw=1.5, label="what the limits allow")
        ax.set_title(f"{names[j]} (limit {limit[j]:g} N m)", fontsize=10)
        ax.set_xlabel("trial")
        if j == 0:
            ax.set_ylabel("peak |u_ff| over the trial (rad/s^2)")
    axes[0].legend(fontsize=7)
    fig.suptitle("weak_actuators: the learned feedforward against the limits, trial by trial")
    save_figure(fig, out / "weak_patients_feedforward", formats=("png",))


def _series(csv_files: str) -> dict:
    """Per (law, scenario): peak |u_ff| (K, n), max |e| (K, n), clipped samples (K, n)."""
    import csv

    rows: dict = {}
    for f in csv_files.split(","):
        for r in csv.DictReader(open(f)):
            key = (r["law"], r["scenario"])
            k, j = int(r["iteration"]) - 1, int(r["joint"]) - 1
            d = rows.setdefault(key, {})
            d[(k, j)] = (
                float(r["peak_abs_feedforward"]),
                float(r["max_abs_error"]),
                int(r["saturated_samples"]),
            )
    out = {}
    for key, d in rows.items():
        K, n = max(k for k, _ in d) + 1, max(j for _, j in d) + 1
        arr = np.array([[d[(k, j)] for j in range(n)] for k in range(K)])
        out[key] = {"ff": arr[..., 0], "maxe": arr[..., 1], "sat": arr[..., 2]}
    return out


def _g(x) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in x) + ")"


def tables(out: Path, project_csv: str, off_csv: str, before_json: str = ""):
    """Markdown of the two tables of docs/weak-patients.md (weak_patients_tables.md).

    RMS error over all joints and samples per trial comes from the windup JSON next to each
    CSV (the CSVs carry max |e| per joint only); growth: trial 50 against trials 1-10 and
    against trials 1-25 (late growth, the windup metric).
    """
    from exo_ilc.io import atomic_write_bytes

    def rms_of(csv_files):
        res = {}
        for f in csv_files.split(","):
            j = Path(f).with_name(Path(f).name.replace("compare_iterations_", "windup_"))
            for key, v in json.loads(j.with_suffix(".json").read_text()).items():
                if v.get("iterations"):
                    _, law, sc = key.split("/")
                    res[(law, sc)] = np.asarray(v["rms_error"])
        return res

    P, O = _series(project_csv), _series(off_csv)
    Prms, Orms = rms_of(project_csv), rms_of(off_csv)
    before = json.loads(Path(before_json).read_text()) if before_json else {}
    skip = {"pd_feedback_only", "sgn_pdd2_open_loop"}
    lines = [
        "| law | scenario | RMS e trial 1 → 5 → 50 | max \\|e\\| trial 50 (j1, j2, j3) "
        "| peak \\|u_ff\\| trials 1–10 → 50 | grows? (50 vs 1–10) | late growth (50 vs 1–25) "
        "| clipped samples, trial 50 |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    met = late_met = total = 0
    for sc in SCEN:
        for law in sorted({k[0] for k in P if k[1] == sc} - skip):
            s, r = P[(law, sc)], Prms[(law, sc)]
            ff = s["ff"]
            g10 = ff[-1] / ff[:10].max(axis=0)
            g25 = ff[-1] / ff[:25].max(axis=0)
            grows, late = bool(np.any(g10 > 1.05)), float(g25.max())
            total += 1
            met += not grows
            late_met += late <= 1.05
            lines.append(
                f"| {law} | {sc} | {r[0]:.4f} → {r[4]:.4f} → {r[-1]:.4f} "
                f"| {', '.join(f'{v:.3g}' for v in s['maxe'][-1])} "
                f"| {_g(ff[:10].max(axis=0))} → {_g(ff[-1])} "
                f"| {'**yes** (' + f'{g10.max():.2f}' + ')' if grows else 'no'} "
                f"| {'**' + f'{late:.2f}' + '**' if late > 1.05 else f'{late:.2f}'} "
                f"| {int(s['sat'][-1].sum())} |"
            )
    lines += ["", f"goal met (50 vs 1–10): {met} of {total}; late growth ≤ 5 %: {late_met}", ""]
    head = (
        "| law | scenario | off: peak \\|u_ff\\| trials 1–10 → 50 | off grows? "
        "| off: RMS e trial 50 "
    )
    if before:
        head += "| projection only: peak \\|u_ff\\| 1–10 → 50 | projection only: RMS e 50 "
    head += "| project: peak \\|u_ff\\| trials 1–10 → 50 | project: RMS e trial 50 |"
    lines += [head, "| --- " * (head.replace("\\|", "").count("|") - 1) + "|"]
    for law, sc in sorted(k for k in P if k[0] not in skip and k in O):
        o, p = O[(law, sc)]["ff"], P[(law, sc)]["ff"]
        og = bool(np.any(o[-1] > 1.05 * o[:10].max(axis=0)))
        row = (
            f"| {law} | {sc} | {_g(o[:10].max(axis=0))} → {_g(o[-1])} | {'yes' if og else 'no'} "
            f"| {Orms[(law, sc)][-1]:.4f} "
        )
        if before:
            b = before.get(f"{law}/{sc}")
            if b is None:
                row += "| – | – "
            else:
                bf = np.asarray(b["ff"])
                row += f"| {_g(bf[:10].max(axis=0))} → {_g(bf[-1])} | {b['rms'][-1]:.4f} "
        row += f"| {_g(p[:10].max(axis=0))} → {_g(p[-1])} | {Prms[(law, sc)][-1]:.4f} |"
        lines.append(row)
    best_rms = 0.03395  # `best` above: the best feasible RMS error on weak_actuators
    dist = []
    for mode, rms in (("project", Prms), ("off", Orms)):
        for (law, sc), r in rms.items():
            if (
                sc == "weak_actuators"
                and law != "sgn_pdd2_open_loop"
                and (mode == "off" or law != "pd_feedback_only")
            ):
                if mode == "off" and law == "constrained_norm_optimal":
                    continue
                dist.append((r[-1] / best_rms - 1, r[4] / best_rms - 1, law, mode))
    lines += ["", "| law | anti-windup | trial 5 | trial 50 |", "| --- | --- | --- | --- |"]
    for d50, d5, law, mode in sorted(dist):
        lines.append(f"| {law} | {mode} | {100 * d5:+.1f} % | {100 * d50:+.1f} % |")
    text = "\n".join(lines) + "\n"
    atomic_write_bytes(out / "weak_patients_tables.md", text.encode())
    print(text)


if __name__ == "__main__":
    what, folder = sys.argv[1], Path(sys.argv[2])
    folder.mkdir(parents=True, exist_ok=True)
    jobs = {
        "windup": windup,
        "best": best,
        "drift": drift,
        "solvers": solvers,
        "figure": figure,
        "figure_csv": figure_csv,
        "tables": tables,
    }
    jobs[what](folder, *sys.argv[3:])
