"""Learning on the musculoskeletal arm (MyoSuite's myoarm_r): trials to tolerance per design.

Every run builds the plant and the law as a scenario would (``MusculoskeletalPlant``,
``law_providers``, the registry's ``make_law`` with a ``LawContext``) and runs
``--trials`` trials of ``newton_ilc`` from zero feedforward, recording every joint's max
|e| per trial. The designs differ only in the patient model's options
(:class:`~exo_ilc.sim.patient_model.PatientModelOptions`) and the law's gains, so the gain
of each part (joint models, secant correction, trust region) is visible::

    python benchmarks/musculoskeletal.py --out benchmarks/musculoskeletal.json
    python benchmarks/musculoskeletal.py --quick   # myo_passive, 2 s reach only

Writes a JSON (per scenario, reference and design: errors per trial, the first trial within
each tolerance and whether it stays within to the last trial) and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.dynamics.joint_models import JointModel
from exo_ilc.reference import Reference
from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant
from exo_ilc.sim.patient_model import PatientModelOptions
from exo_ilc.sim.providers import law_providers

TARGET = np.array([np.pi / 2, np.pi / 4, np.pi / 6])
SCENARIOS = {
    "myo_passive": {},
    "myo_tone": {"tone": {"all": 0.05}},
    "myo_spastic": {"spasticity": {"gain": 1.0}},
}
#: name -> (PatientModelOptions keywords, newton_ilc params)
DESIGNS = {
    "rigid identification (before)": ({}, {}),
    "rigid, one damped step": ({"secant_pairs": 0, "trust_region": True}, {"r": 1e-7}),
    "joint models": ({"joint_model": JointModel(), "trust_region": True}, {"r": 1e-7}),
    "secant": ({"secant_pairs": 3}, {"r": 1e-7}),
    "secant + trust region": ({"secant_pairs": 3, "trust_region": True}, {"r": 1e-7}),
    "joint models + secant + trust region": (
        {"joint_model": JointModel(), "secant_pairs": 3, "trust_region": True},
        {"r": 1e-7},
    ),
}
TOLERANCES = (0.05, 5e-3, 1e-3)


def reference(kind: str, dt: float) -> Reference:
    """The 2 s reach to TARGET, or the 4 s reach-and-return."""
    if kind == "reach_2s":
        return Reference.quintic(TARGET, duration=2.0, dt=dt)

    def f(t):
        s = np.where(t <= 2.0, t / 2.0, (4.0 - t) / 2.0)
        s = np.clip(s, 0.0, 1.0)
        return np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, TARGET)

    return Reference.from_callable(f, duration=4.0, dt=dt, name="reach_and_return")


def run(scenario: str, kind: str, design: str, trials: int, dt: float, kp: float, kv: float):
    """Max |e| per trial and joint of one design on one scenario and reference."""
    ref = reference(kind, dt)
    plant = MusculoskeletalPlant(**SCENARIOS[scenario])
    fb = PDFeedback(np.full(3, kp), np.full(3, kv))
    opts, params = DESIGNS[design]
    prov = law_providers(plant, ref, patient_options=PatientModelOptions(**opts))
    law, fb = make_law("newton_ilc", LawContext(fb, ref.dt, ref.t.size, providers=prov), params)
    u = np.zeros((ref.t.size, 3))
    errors, peak = [], []
    for _ in range(trials):
        data = plant.run_trial(u, ref, fb).data
        errors.append(np.abs(data.e).max(axis=0).tolist())
        try:
            up = law.update(data)
        except Exception as exc:  # a diverged model or plant: the run ends here
            errors.append(f"stopped: {type(exc).__name__}")
            break
        u = up.u_ff
        peak.append(float(np.abs(u).max()))
    return errors, peak


def first_within(errors, tol):
    """(first trial within tol, whether every later trial stays within)."""
    e = [max(x) if isinstance(x, list) else np.inf for x in errors]
    for i, v in enumerate(e):
        if v < tol:
            return i + 1, all(w < tol for w in e[i:])
    return None, False


def main(argv=None):
    """Run the grid, write the JSON, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/musculoskeletal.json")
    ap.add_argument("--trials", type=int, default=15)
    ap.add_argument("--dt", type=float, default=2e-3)
    ap.add_argument("--kp", type=float, default=2500.0)
    ap.add_argument("--kv", type=float, default=100.0)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--designs", nargs="*", default=list(DESIGNS))
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--references", nargs="*", default=["reach_2s", "reach_and_return_4s"])
    a = ap.parse_args(argv)
    grid = (
        [("myo_passive", "reach_2s")]
        if a.quick
        else [(s, r) for s in a.scenarios for r in a.references]
    )
    out = {"dt": a.dt, "kp": a.kp, "kv": a.kv, "trials": a.trials, "runs": []}
    print("| scenario | reference | design | max e trial 1 | best | trial <0.05 | <5e-3 | <1e-3 |")
    print("|---|---|---|---|---|---|---|---|")
    for scenario, kind in grid:
        for design in a.designs:
            t0 = time.time()
            errors, peak = run(scenario, kind, design, a.trials, a.dt, a.kp, a.kv)
            hits = {str(t): first_within(errors, t) for t in TOLERANCES}
            e = [max(x) for x in errors if isinstance(x, list)]
            out["runs"].append({
                "scenario": scenario, "reference": kind, "design": design,
                "max_abs_error": errors, "peak_feedforward": peak, "within": hits,
                "seconds": time.time() - t0,
            })  # fmt: skip
            cells = [
                "-" if h[0] is None else f"{h[0]}" + ("" if h[1] else " (leaves)")
                for h in hits.values()
            ]
            print(f"| {scenario} | {kind} | {design} | {e[0]:.3g} | {min(e):.3g} | "
                  + " | ".join(cells) + " |", flush=True)  # fmt: skip
            with open(a.out, "w") as fh:
                json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
