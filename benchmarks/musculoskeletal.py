"""Learning on the musculoskeletal arm (MyoSuite's myoarm_r): registry laws, trial by trial.

Every run builds the plant and the law as a scenario would (``MusculoskeletalPlant``,
``law_providers``, the registry's ``make_law`` with a ``LawContext``) and runs ``trials``
trials from zero feedforward, recording per trial every joint's max |e|, the update's wall
time and the samples where the exoskeleton's torque exceeded the effort limits::

    python benchmarks/musculoskeletal.py --out benchmarks/musculoskeletal.json
    python benchmarks/musculoskeletal.py --select 'passive/reach_2s/patient_ilc'  # a regex
    python benchmarks/musculoskeletal.py --list                # the runs' ids
    python benchmarks/musculoskeletal.py --table               # the table of --out, no runs

The grid (ids ``patient/reference/law[/variant]``):

* patients: ``passive`` (muscles as shipped), ``tone_0.03`` / ``tone_0.05`` (constant
  activation of every muscle), ``spastic`` (stretch reflex of the elbow muscles, gain 1,
  threshold 0.1 L0/s, 30 ms: the ``myo_spastic`` scenario), the passive arm under softer
  inner loops (``kp400`` Kp 400 s^-2 / Kv 40 s^-1, ``kp100`` 100 / 20; default 2500 / 100),
  and ``noise``: encoder noise on the recorded q (white, sigma 1e-4 rad, then quantised to
  2^-16 rev), qd and qdd derived from it by the session's zero-phase Savitzky-Golay filter
  (``zero_phase_derivatives``, 50 ms window, order 4), u rebuilt from the noisy q and tau
  the torque applied -- what ``exo-ilc session simulate --noise`` hands the law; the loop
  itself runs on the true q. Errors are judged on the true q (the measured one is recorded
  too);
* references: ``reach_2s`` the 2 s quintic from rest at 0 to (pi/2, pi/4, pi/6) rad,
  ``reach_and_return_4s`` that reach and back in 4 s, ``note_2.5s`` the 2.5 s quintic
  (0.3, 0.25, 0.4) -> (0.7, 0.7, 1.1) rad; 2 ms grid;
* laws: ``patient_ilc`` (the session default) and ``increment_ilc``, registry defaults;
  ``newton_ilc`` (defaults) on the passive arm for contrast; variants with other parameters.

Writes the JSON after every run (``--resume`` skips the ids already in it) and prints a
markdown table.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.dynamics.trial_data import zero_phase_derivatives
from exo_ilc.reference import Reference
from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant
from exo_ilc.sim.providers import law_providers

TARGET = np.array([np.pi / 2, np.pi / 4, np.pi / 6])
DT = 2e-3
#: patient -> (MusculoskeletalPlant keywords, Kp, Kv, encoder noise sigma in rad)
PATIENTS = {
    "passive": ({}, 2500.0, 100.0, 0.0),
    "tone_0.03": ({"tone": {"all": 0.03}}, 2500.0, 100.0, 0.0),
    "tone_0.05": ({"tone": {"all": 0.05}}, 2500.0, 100.0, 0.0),
    "spastic": ({"spasticity": {"gain": 1.0}}, 2500.0, 100.0, 0.0),
    "kp400": ({}, 400.0, 40.0, 0.0),
    "kp100": ({}, 100.0, 20.0, 0.0),
    "noise": ({}, 2500.0, 100.0, 1e-4),
}
REFERENCES = ("reach_2s", "reach_and_return_4s", "note_2.5s")
QUANTUM = 2 * np.pi / 2**16  # rad: one count of a 16-bit encoder
TOLERANCES = (5e-3, 2e-3, 1e-3, 2e-4)


def _grid() -> dict:
    """id -> run spec."""
    runs = {}

    def add(patient, ref, law, params=None, variant=None, trials=15):
        key = f"{patient}/{ref}/{law}" + (f"/{variant}" if variant else "")
        runs[key] = {"patient": patient, "reference": ref, "law": law,
                     "params": params or {}, "trials": trials}  # fmt: skip

    for ref in REFERENCES:
        for law in ("patient_ilc", "increment_ilc", "newton_ilc"):
            add("passive", ref, law)
    for patient in ("tone_0.03", "tone_0.05", "spastic"):
        for ref in ("reach_2s", "note_2.5s"):
            for law in ("patient_ilc", "increment_ilc"):
                add(patient, ref, law)
    for patient in ("kp400", "kp100"):
        for law in ("patient_ilc", "increment_ilc"):
            add(patient, "reach_2s", law)
        add(patient, "note_2.5s", "patient_ilc")
    for ref in ("reach_2s", "note_2.5s"):
        add("noise", ref, "patient_ilc")
        add("noise", ref, "increment_ilc")
        for cutoff in (10, 20, 40):
            add("noise", ref, "patient_ilc", {"cutoff": cutoff}, f"cutoff{cutoff}")
    # parameter variants of the default law on the passive arm and with tone
    variants = {
        "rho1e-3": {"rho": 1e-3},
        "rho1e-2": {"rho": 1e-2},
        "knots9": {"knots": 9},
        "forget0.7": {"forgetting": 0.7},
        "forget0.5": {"forgetting": 0.5},
        "secant2": {"secant_pairs": 2},
        "prior1e-2": {"prior_weight": 1e-2},
    }
    for name, params in variants.items():
        for patient, ref in (("passive", "reach_2s"), ("tone_0.05", "note_2.5s")):
            add(patient, ref, "patient_ilc", params, name, trials=10)
    # the prefilter without noise, the spastic arm with a larger regularisation
    for cutoff in (5, 10):
        for ref in ("reach_2s", "note_2.5s"):
            if cutoff == 5:
                add("noise", ref, "patient_ilc", {"cutoff": 5}, "cutoff5")
            else:
                add("passive", ref, "patient_ilc", {"cutoff": 10}, "cutoff10", trials=10)
    add("tone_0.05", "note_2.5s", "patient_ilc", {"cutoff": 10}, "cutoff10", trials=10)
    for rho in (3e-2, 1e-1):
        add("spastic", "reach_2s", "patient_ilc", {"rho": rho}, f"rho{rho:g}", trials=10)
    for patient, ref in (
        ("tone_0.03", "note_2.5s"),
        ("passive", "reach_and_return_4s"),
        ("tone_0.05", "reach_2s"),
        ("kp400", "note_2.5s"),
    ):
        add(patient, ref, "patient_ilc", {"cutoff": 10}, "cutoff10", trials=10)
    for patient in ("passive", "tone_0.03", "tone_0.05"):
        add(patient, "note_2.5s", "patient_ilc", {"cutoff": 20}, "cutoff20", trials=10)
    # without the secant pair (the default's one): noise-free and with encoder noise
    for patient, ref in (("passive", "reach_2s"), ("passive", "reach_and_return_4s"),
                         ("noise", "reach_2s"), ("noise", "note_2.5s")):  # fmt: skip
        add(patient, ref, "patient_ilc", {"secant_pairs": 0}, "secant0")
    for ref in ("reach_2s", "note_2.5s"):
        add("noise", ref, "patient_ilc", {"secant_pairs": 0, "cutoff": 10}, "secant0_cutoff10")
    # the threshold between the rigid identification's steps and the increment's
    add("tone_0.03", "note_2.5s", "patient_ilc", {"rigid_residual": 0.15}, "rigid0.15", trials=10)
    for ref in ("reach_2s", "note_2.5s"):
        add("passive", ref, "patient_ilc", {"rigid_residual": 1.0}, "rigid1", trials=10)
    return runs


RUNS = _grid()


def reference(kind: str, dt: float = DT) -> Reference:
    """One of REFERENCES on a grid of dt."""
    if kind == "reach_2s":
        return Reference.quintic(TARGET, duration=2.0, dt=dt)
    if kind == "note_2.5s":
        q0, q1 = np.array([0.3, 0.25, 0.4]), np.array([0.7, 0.7, 1.1])

        def f(t):
            s = np.clip(t / 2.5, 0.0, 1.0)
            return q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, q1 - q0)

        return Reference.from_callable(f, duration=2.5, dt=dt, name="note")
    if kind == "reach_and_return_4s":

        def g(t):
            s = np.where(t <= 2.0, t / 2.0, (4.0 - t) / 2.0)
            s = np.clip(s, 0.0, 1.0)
            return np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, TARGET)

        return Reference.from_callable(g, duration=4.0, dt=dt, name="reach_and_return")
    raise ValueError(f"unknown reference {kind!r}")


def encoder(data: TrialData, torque, fb: PDFeedback, sigma: float, rng) -> TrialData:
    """The trial as an encoder records it: noisy, quantised q; qd, qdd, u derived from it."""
    q = data.q + rng.normal(0.0, sigma, data.q.shape)
    q = np.round(q / QUANTUM) * QUANTUM
    _, qd, qdd = zero_phase_derivatives(data.t, q)
    u = data.u_ff + fb(data.q_ref - q, data.qd_ref - qd)
    return TrialData(data.t, q, qd, qdd, u, data.u_ff, data.q_ref, data.qd_ref, data.qdd_ref,
                     tau=np.array(torque, float))  # fmt: skip


def run(spec: dict, log=print) -> dict:
    """One run: per trial max |e| per joint, update time, samples over the effort limits."""
    kw, kp, kv, sigma = PATIENTS[spec["patient"]]
    ref = reference(spec["reference"])
    plant = MusculoskeletalPlant(**kw)
    fb = PDFeedback(np.full(3, kp), np.full(3, kv))
    ctx = LawContext(fb, ref.dt, ref.t.size, providers=law_providers(plant, ref))
    law, fb = make_law(spec["law"], ctx, spec["params"])
    rng = np.random.default_rng(0)
    lim = plant.effort_limit
    u = np.zeros((ref.t.size, 3))
    out = {"max_abs_error": [], "max_abs_error_measured": [], "update_seconds": [],
           "over_limit_samples": [], "peak_torque": [], "stopped": None}  # fmt: skip
    for k in range(spec["trials"]):
        try:
            res = plant.run_trial(u, ref, fb)
        except Exception as exc:  # a diverged plant ends the run
            out["stopped"] = f"trial {k + 1}: {type(exc).__name__}: {exc}"[:300]
            break
        d = res.data
        torque = np.asarray(res.torque)
        out["max_abs_error"].append(np.abs(d.e).max(axis=0).tolist())
        out["over_limit_samples"].append(int((np.abs(torque) > lim).any(axis=1).sum()))
        out["peak_torque"].append(np.abs(torque).max(axis=0).tolist())
        seen = encoder(d, torque, fb, sigma, rng) if sigma > 0 else d
        out["max_abs_error_measured"].append(np.abs(seen.e).max(axis=0).tolist())
        log(f"  {k + 1:2d} " + " ".join(f"{x:.2e}" for x in out["max_abs_error"][-1])
            + f"  over {out['over_limit_samples'][-1]}")  # fmt: skip
        if k == spec["trials"] - 1:
            break
        t0 = time.perf_counter()
        try:
            up = law.update(seen)
        except Exception as exc:  # noqa: BLE001 - a refused update ends the run, recorded
            out["stopped"] = f"update {k + 1}: {type(exc).__name__}: {exc}"[:300]
            break
        out["update_seconds"].append(time.perf_counter() - t0)
        u = up.u_ff
        info = {key: float(np.ravel(v)[0]) for key, v in up.info.items()}
        out.setdefault("info", []).append(info)
        log(f"     update {out['update_seconds'][-1]:.2f} s "
            + " ".join(f"{a}={b:.3g}" for a, b in info.items()))  # fmt: skip
    out["effort_limit"] = lim.tolist()
    return out


def first_within(errors, tol):
    """(first trial within tol on every joint or None, whether every later trial stays)."""
    e = [max(x) for x in errors]
    for i, v in enumerate(e):
        if v < tol:
            return i + 1, all(w < tol for w in e[i:])
    return None, False


def summary(key: str, r: dict) -> dict:
    """What the table shows of one run."""
    e = [max(x) for x in r["max_abs_error"]]
    hits = {str(t): first_within(r["max_abs_error"], t) for t in TOLERANCES}
    up = r["update_seconds"] or [np.nan]
    return {
        "id": key,
        "trial1": e[0] if e else np.nan,
        "trial3": e[2] if len(e) > 2 else np.nan,
        "trial5": e[4] if len(e) > 4 else np.nan,
        "last": e[-1] if e else np.nan,
        "best": min(e) if e else np.nan,
        "within": hits,
        "update_median": float(np.median(up)),
        "update_max": float(np.max(up)),
        "over": int(sum(r["over_limit_samples"])),
        "trials": len(e),
    }


def table(results: dict) -> str:
    """The markdown table of every run."""
    lines = [
        "| run | trial 1 | 3 | 5 | last | best | first < 5e-3 | < 2e-3 | < 1e-3 | < 2e-4 | "
        "update median / max (s) | samples over limits | trials |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, r in results.items():
        s = summary(key, r)
        cells = [
            "never" if h[0] is None else f"{h[0]}" + ("" if h[1] else " (leaves)")
            for h in s["within"].values()
        ]
        stop = " (stopped)" if r.get("stopped") else ""
        lines.append(
            f"| {key}{stop} | {s['trial1']:.2e} | {s['trial3']:.2e} | {s['trial5']:.2e} | "
            f"{s['last']:.2e} | {s['best']:.2e} | " + " | ".join(cells)
            + f" | {s['update_median']:.2f} / {s['update_max']:.2f} | {s['over']} | "
            f"{s['trials']} |"
        )  # fmt: skip
    return "\n".join(lines)


def main(argv=None):
    """Run the selected runs, write the JSON after each, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/musculoskeletal.json")
    ap.add_argument("--select", default=None, help="regex on the run ids")
    ap.add_argument("--exclude", default=None, help="regex on the run ids to leave out")
    ap.add_argument("--resume", action="store_true", help="skip the ids already in --out")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--table", action="store_true", help="print the table of --out only")
    ap.add_argument("--trials", type=int, default=None, help="override every run's trials")
    ap.add_argument("--shard", default=None, help="I/N: every N-th selected run from the I-th")
    ap.add_argument("--merge", nargs="*", default=None, help="join these JSONs into --out")
    a = ap.parse_args(argv)
    keys = [k for k in RUNS if (a.select is None or re.search(a.select, k))]
    keys = [k for k in keys if a.exclude is None or not re.search(a.exclude, k)]
    if a.shard:
        i, n = (int(x) for x in a.shard.split("/"))
        keys = keys[i::n]
    if a.list:
        print("\n".join(keys))
        return
    path = Path(a.out)
    data = json.loads(path.read_text()) if path.exists() and (a.resume or a.table) else {}
    data.setdefault("dt", DT)
    data.setdefault("runs", {})
    if a.merge:
        for other in a.merge:
            data["runs"].update(json.loads(Path(other).read_text())["runs"])
        data["runs"] = {k: data["runs"][k] for k in RUNS if k in data["runs"]}
        path.write_text(json.dumps(data, indent=1))
        a.table = True
    if not a.table:
        for key in keys:
            if a.resume and key in data["runs"]:
                continue
            spec = dict(RUNS[key])
            if a.trials:
                spec["trials"] = a.trials
            print(f"== {key}", flush=True)
            t0 = time.perf_counter()
            r = run(spec, log=lambda s: print(s, flush=True))
            r.update(spec)
            r["seconds"] = time.perf_counter() - t0
            data["runs"][key] = r
            path.write_text(json.dumps(data, indent=1))
            print(f"== {key} done in {r['seconds']:.0f} s", flush=True)
    print(table({k: data["runs"][k] for k in data["runs"] if not keys or k in keys}))


if __name__ == "__main__":
    main()
