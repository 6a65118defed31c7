"""The measurement behind docs/learning-the-patient.md: learned laws on mismatched arms.

    PYTHONPATH=src python benchmarks/learning_the_patient.py --out runs/patient [--iterations 50]
        [--workers 2] [--quick] [--cases masses_-20%,mass_mismatch:newton_ilc] [--params JSON]

Runs the paper scenario (5 s, 1 ms, eta of eq. 19) on the nonlinear arm for every case below,
seeded, in a process pool, and writes into ``--out``:

* ``results.json`` -- per case the max |e| per trial and joint, the first trial within
  1e-3 rad per joint, the wall-clock time, and for the learned laws the identified against
  the true parameters of the last trial;
* ``learning_the_patient.png`` -- max |e| over the joints per trial, one panel per scenario.

Cases: ``newton_ilc``, ``newton_ilc_adaptive_ct`` and ``norm_optimal`` (nominal LTI model,
for contrast) on ``mass_mismatch``, ``length_mismatch``, ``combined_mismatch`` and
``mismatch_noise``; ``newton_ilc`` on the mismatches it was not tuned on (masses -20 % and
+35 %, lengths -10 % and +10 %). ``--quick`` runs 1 s trials, 4 iterations, two cases (a
smoke run). ``--cases`` keeps only the named cases (``LABEL`` or ``LABEL:LAW``, comma
separated; with ``--resume`` the new results join the old ones); ``LABEL:LAW`` with any
registered law runs that law on the label's case (e.g. ``mass_mismatch:patient_ilc``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from exo_ilc.control.registry import REGISTRY  # noqa: E402
from exo_ilc.io import atomic_write_bytes  # noqa: E402
from exo_ilc.studies.cases import run_case  # noqa: E402

TOL = 1e-3
SCENARIOS = ("mass_mismatch", "length_mismatch", "combined_mismatch", "mismatch_noise")
LAWS = ("newton_ilc", "newton_ilc_adaptive_ct", "norm_optimal")
HELD_OUT = {
    "masses_-20%": {"nonlinear": {"patient_mass_factor": 0.8}},
    "masses_+35%": {"nonlinear": {"patient_mass_factor": 1.35}},
    "lengths_-10%": {"nonlinear": {"patient_mass_factor": 1.0, "patient_length_factor": 0.9}},
    "lengths_+10%": {"nonlinear": {"patient_mass_factor": 1.0, "patient_length_factor": 1.1}},
}


def _true_parameters(arms, ident):
    model = arms.patient.model
    names = list(model.names)
    out = {}
    for b in ident.body_names:
        out[b] = model.inertias[names.index(b)].toDynamicParameters().tolist()
    nominal = arms.nominal.model
    lengths = {}
    for j in ident.length_joints:
        i = names.index(j)
        lengths[j] = float(
            np.linalg.norm(model.jointPlacements[i].translation)
            / np.linalg.norm(nominal.jointPlacements[i].translation)
        )
    return out, lengths


def run_one(case, params=None):
    label, scenario, law, override, iterations = case
    start = time.perf_counter()
    res = run_case(law, scenario, iterations, seed=0, override=override, params=params, models=True)
    seconds = time.perf_counter() - start
    run = res.run
    out = {
        "label": label,
        "scenario": scenario,
        "law": law,
        "override": override,
        "params": params or {},
        "seconds": seconds,
        "stopped": run.stopped,
        "max_abs_error": run.records["max_abs_error"].tolist(),
        "first_within": run.first_within(TOL),
    }
    if res.provider is not None and res.provider.latest is not None:
        ident = res.provider.latest
        out["relative_residuals"] = [h.relative_residual for h in res.provider.history]
        out["prior_relative_residuals"] = [h.prior_relative_residual for h in res.provider.history]
        out["identifications_rejected"] = list(res.provider.rejected)
        out["identification_distrusted_at"] = res.provider.distrusted_at
        true, lengths = _true_parameters(res.arms, ident)
        out["identification"] = {
            "bodies": list(ident.body_names),
            "estimate": ident.parameters.tolist(),
            "standard_error": np.where(
                np.isfinite(ident.standard_errors), ident.standard_errors, -1.0
            ).tolist(),
            "prior": ident.prior.tolist(),
            "true": [true[b] for b in ident.body_names],
            "estimable": ident.estimable.tolist(),
            "length_joints": list(ident.length_joints),
            "length_factors": ident.length_factors.tolist(),
            "true_length_factors": [lengths[j] for j in ident.length_joints],
            "relative_residual": ident.relative_residual,
            "messages": list(ident.messages),
        }
    return out


def figure(results, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(SCENARIOS) + ["held_out"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), sharey=True)
    for ax, panel in zip(axes, panels, strict=True):
        for r in results:
            held_out = r["label"] in HELD_OUT
            if (panel == "held_out") != held_out:
                continue
            if panel != "held_out" and r["scenario"] != panel:
                continue
            err = np.max(np.asarray(r["max_abs_error"]), axis=1)
            name = r["label"] if panel == "held_out" else r["law"]
            ax.semilogy(np.arange(1, err.size + 1), err, marker=".", label=name)
        ax.axhline(TOL, color="k", lw=0.8, ls="--")
        ax.axvline(3, color="grey", lw=0.6, ls=":")
        ax.set_title(panel)
        ax.set_xlabel("trial")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("max over joints of max |e| (rad)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(results) -> str:
    """The tables of docs/learning-the-patient.md from the results."""
    lines = [
        "| scenario | law | trial 1 | 2 | 3 | 4 | 5 | 6 | worst of trials 3-K | first within 1e-3 "
        "(j1, j2, j3) | trials |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        err = np.max(np.asarray(r["max_abs_error"]), axis=1)
        first = ", ".join("never" if f is None else str(f) for f in r["first_within"])
        cells = " | ".join(f"{x:.1e}" for x in err[:6])
        lines.append(
            f"| {r['label']} | {r['law']} | {cells} | {err[2:].max():.1e} | {first} | {err.size} |"
        )
    lines += ["", "Identified against true parameters (last trial of `newton_ilc`):", ""]
    for r in results:
        ident = r.get("identification")
        if r["law"] != "newton_ilc" or not ident:
            continue
        lines += [f"**{r['label']}** (relative residual {ident['relative_residual']:.1e})", ""]
        lines += ["| parameter | prior | estimate | true | identifiable |", "|---|---|---|---|---|"]
        for b, body in enumerate(ident["bodies"]):
            for i in (0, 3, 4, 6, 9):
                name = (
                    "m",
                    "mc_x",
                    "mc_y",
                    "mc_z",
                    "I_xx",
                    "I_xy",
                    "I_yy",
                    "I_xz",
                    "I_yz",
                    "I_zz",
                )[i]
                lines.append(
                    f"| {body}.{name} | {ident['prior'][b][i]:.5f} | "
                    f"{ident['estimate'][b][i]:.5f} | {ident['true'][b][i]:.5f} | "
                    f"{'yes' if ident['estimable'][b][i] else 'no'} |"
                )
        for j, est, tru in zip(
            ident["length_joints"],
            ident["length_factors"],
            ident["true_length_factors"],
            strict=True,
        ):
            lines.append(f"| {j} length factor | 1 | {est:.5f} | {tru:.5f} | yes |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--held-out-iterations", type=int, default=None)
    ap.add_argument(
        "--resume", action="store_true", help="keep the cases already in OUT/results.json"
    )
    ap.add_argument(
        "--cases",
        default=None,
        help="comma-separated LABEL or LABEL:LAW (e.g. masses_-20%%:newton_ilc); default all",
    )
    ap.add_argument("--params", default="{}", help="the law's parameters as JSON (every case)")
    args = ap.parse_args(argv)
    params = json.loads(args.params)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = []
    if args.quick:
        short = {"run": {"duration": 1.0}}
        cases = [
            ("mass_mismatch", "mass_mismatch", "newton_ilc", short, 4),
            ("mass_mismatch", "mass_mismatch", "norm_optimal", short, 4),
        ]
    else:
        K = args.iterations
        KH = args.held_out_iterations or K
        # The learned law first, then the held-out mismatches, then the contrasts.
        cases += [(sc, sc, "newton_ilc", None, K) for sc in SCENARIOS]
        cases += [(lb, "mass_mismatch", "newton_ilc", ov, KH) for lb, ov in HELD_OUT.items()]
        cases += [(sc, sc, "norm_optimal", None, K) for sc in SCENARIOS]
        cases += [(sc, sc, "newton_ilc_adaptive_ct", None, K) for sc in SCENARIOS]
    if args.cases:
        wanted = [w.strip() for w in args.cases.split(",") if w.strip()]
        known = {c[0] for c in cases} | {f"{c[0]}:{c[2]}" for c in cases}
        # LABEL:LAW with a known label and any registered law: that law on the label's case
        labels = {c[0]: c for c in cases}
        extra = []
        for w in wanted:
            label, _, law = w.partition(":")
            if w not in known and law in REGISTRY and label in labels:
                _, sc, _, ov, k = labels[label]
                extra.append((label, sc, law, ov, k))
                known.add(w)
        unknown = [w for w in wanted if w not in known]
        if unknown:
            ap.error(f"--cases: unknown case {unknown[0]!r} (known: {sorted(known)})")
        cases = [c for c in cases if c[0] in wanted or f"{c[0]}:{c[2]}" in wanted] + extra
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    results = []
    if args.resume and (out / "results.json").exists():
        results = json.loads((out / "results.json").read_text())
        done = {(r["label"], r["law"]) for r in results}
        cases = [c for c in cases if (c[0], c[2]) not in done]

    def keep(r):  # written after every case: a long run can be read while it goes on
        results.append(r)
        atomic_write_bytes(out / "results.json", json.dumps(results, indent=1).encode())
        print(f"done {r['label']} {r['law']} in {r['seconds']:.0f} s", flush=True)

    if args.workers == 1:
        for c in cases:
            keep(run_one(c, params))
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            for fut in as_completed([pool.submit(run_one, c, params) for c in cases]):
                keep(fut.result())
    rank = {law: i for i, law in enumerate(LAWS)}
    results.sort(key=lambda r: (rank.get(r["law"], len(LAWS)), r["label"]))
    atomic_write_bytes(out / "results.json", json.dumps(results, indent=1).encode())
    figure(results, out / "learning_the_patient.png")
    atomic_write_bytes(out / "tables.md", markdown(results).encode())
    for r in results:
        err = np.max(np.asarray(r["max_abs_error"]), axis=1)
        print(
            f"{r['label']:>18} {r['law']:>24}  first within {r['first_within']}  "
            f"trials 1-6: {' '.join(f'{x:.1e}' for x in err[:6])}  max after 3: "
            f"{err[2:].max():.1e}  {r['seconds']:.0f} s"
        )


if __name__ == "__main__":
    main()
