"""Learning a patient whose structure the model does not share: the MyoArm, per trial.

    python benchmarks/unknown_patient.py --law patient_ilc --ref note --trials 6
    python benchmarks/unknown_patient.py --law increment_ilc --ref reach2 --trials 12

Runs ``--trials`` trials of a registered law from zero feedforward on MyoSuite's MyoArm
(``MusculoskeletalPlant``, the ``myo`` extra) with Kp = 2500 s^-2, Kv = 100 s^-1 on a 2 ms
grid, and prints every joint's max |e| per trial and each update's time and diagnostics.
References: ``note`` a 2.5 s quintic (0.3, 0.25, 0.4) -> (0.7, 0.7, 1.1) rad; ``reach2`` a
2 s quintic from rest at 0 to (pi/2, pi/4, pi/6) rad; ``rr`` that reach and back in 4 s.
``--scen`` sets MusculoskeletalPlant options as JSON (e.g. '{"tone": {"all": 0.03}}').
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.reference import Reference
from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant
from exo_ilc.sim.providers import law_providers

p = argparse.ArgumentParser()
p.add_argument("--law", default="increment_ilc")
p.add_argument("--params", default="{}")
p.add_argument("--trials", type=int, default=10)
p.add_argument("--ref", default="reach2")
p.add_argument("--dt", type=float, default=0.002)
p.add_argument("--kp", type=float, default=2500.0)
p.add_argument("--kv", type=float, default=100.0)
p.add_argument("--scen", default="{}")
p.add_argument("--noise", type=float, default=0.0)
a = p.parse_args()
TARGET = np.array([np.pi / 2, np.pi / 4, np.pi / 6])
if a.ref == "reach2":
    ref = Reference.quintic(TARGET, duration=2.0, dt=a.dt)
elif a.ref == "note":
    q0 = np.array([0.3, 0.25, 0.4])
    q1 = np.array([0.7, 0.7, 1.1])

    def f(t):
        s = np.clip(t / 2.5, 0, 1)
        return q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, q1 - q0)

    ref = Reference.from_callable(f, duration=2.5, dt=a.dt, name="note")
else:

    def f(t):
        s = np.where(t <= 2.0, t / 2.0, (4.0 - t) / 2.0)
        s = np.clip(s, 0.0, 1.0)
        return np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, TARGET)

    ref = Reference.from_callable(f, duration=4.0, dt=a.dt, name="rr")
plant = MusculoskeletalPlant(**json.loads(a.scen))
fb = PDFeedback(np.full(3, a.kp), np.full(3, a.kv))
prov = law_providers(plant, ref)
law, fb = make_law(a.law, LawContext(fb, ref.dt, ref.t.size, providers=prov), json.loads(a.params))
u = np.zeros((ref.t.size, 3))
for it in range(a.trials):
    d = plant.run_trial(u, ref, fb).data
    print(it + 1, " ".join(f"{x:.2e}" for x in np.abs(d.e).max(0)), flush=True)
    t0 = time.time()
    up = law.update(d)
    u = up.u_ff
    print(
        f"   update {time.time() - t0:.2f} s",
        {k: float(v[0]) for k, v in up.info.items()},
        flush=True,
    )
