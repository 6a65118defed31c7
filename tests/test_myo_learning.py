"""newton_ilc on the musculoskeletal arm (real MuJoCo, MyoSuite's myoarm_r), built as a
scenario builds it: the plant, law_providers, make_law with a LawContext. A 1 s reach at
4 ms, a few trials; skipped without MyoSuite."""

import numpy as np
import pytest

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.control.secant import SecantLifted
from exo_ilc.reference import Reference
from exo_ilc.sim.patient_model import PatientModelOptions
from exo_ilc.sim.providers import law_providers

#: MyoSuite's arm (MuJoCo) in every test here.
pytestmark = pytest.mark.myo

STIFF = PDFeedback(np.full(3, 2500.0), np.full(3, 100.0))


@pytest.fixture(scope="module")
def plant():
    pytest.importorskip("myo_sim")
    pytest.importorskip("mujoco")
    from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant

    return MusculoskeletalPlant()


def _learn(plant, options, params, trials=4):
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], duration=1.0, dt=4e-3)
    prov = law_providers(plant, ref, patient_options=options)
    assert "patient_model" in prov  # built for any plant with a nominal arm
    law, fb = make_law("newton_ilc", LawContext(STIFF, ref.dt, ref.t.size, providers=prov),
                       params)  # fmt: skip
    u, errors = np.zeros((ref.t.size, 3)), []
    for _ in range(trials):
        data = plant.run_trial(u, ref, fb).data
        errors.append(float(np.abs(data.e).max()))
        u = law.update(data).u_ff
    return errors, law


def test_newton_ilc_with_the_secant_correction_learns_on_the_myoarm(plant):
    options = PatientModelOptions(secant_pairs=3, trust_region=True)
    errors, law = _learn(plant, options, {"r": 1e-7})
    assert errors[0] > 0.05  # the arm is not the model's
    assert max(errors[1:]) < errors[0] and errors[-1] < 0.6 * errors[0], errors
    provider = law.model_for
    assert len(provider.inputs) == 4
    # The last step was taken on the model corrected by the recorded pairs.
    assert isinstance(provider._predicted[0], SecantLifted)
    assert provider._predicted[0].pairs == 3


def test_the_rigid_patient_model_runs_on_the_myoarm_unchanged(plant):
    errors, law = _learn(plant, None, {}, trials=2)
    assert law.model_for.options == PatientModelOptions()
    assert errors[1] < errors[0]
