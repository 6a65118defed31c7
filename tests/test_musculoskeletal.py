"""The MyoArm as a plant: the coordinate mapping, the torque coupling, the options, a trial.

Real MuJoCo (MyoSuite's myoarm_r), short trials (a few hundred ms at 1 ms), fixed seeds. The
tests that need MyoSuite skip when it is not installed; the mapping and the options'
validation need only numpy.
"""

import builtins
import pickle

import numpy as np
import pytest

from exo_ilc.control.base import PDFeedback
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.myo.mapping import ShoulderMapping, _exo_rotation
from exo_ilc.sim.myo.model import MyoOptions

#: MyoSuite's arm (MuJoCo) in every test here.
pytestmark = pytest.mark.myo

STIFF = PDFeedback(np.array([2500.0] * 3), np.array([100.0] * 3))


def _random_exo_angles(rng, n):
    """Exoskeleton angles over the ranges a reach uses (away from q2 = 90 degrees)."""
    return np.column_stack([
        rng.uniform(-0.7, 2.5, n), rng.uniform(-1.0, 1.3, n),
        rng.uniform(-0.5, 0.5, n), rng.uniform(0.0, 2.2, n),
    ])  # fmt: skip


@pytest.fixture(scope="module")
def mujoco():
    pytest.importorskip("myo_sim")
    return pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def plant(mujoco):
    from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant

    return MusculoskeletalPlant()


@pytest.fixture(scope="module")
def plant_without_passive(mujoco):
    from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant

    return MusculoskeletalPlant(passive_scale=0.0)


def _hold(q, samples=400):
    return Reference.from_arrays(np.arange(samples) * 1e-3, np.tile(q, (samples, 1)))


def _moving(duration=0.3):
    """A reference still moving at its end (so the last sample has a velocity)."""
    return Reference.from_callable(
        lambda t: np.column_stack([0.4 + 0.3 * t, 0.3 + 0.2 * t, 0.5 + 0.4 * t]),
        duration=duration, dt=1e-3,
    )  # fmt: skip


def test_mapping_round_trip_is_exact_both_ways():
    mp = ShoulderMapping()
    rng = np.random.default_rng(0)
    for x in _random_exo_angles(rng, 500):
        m = mp.to_model(x, plane_hint=0.3)
        np.testing.assert_allclose(mp.to_exo(m), x, rtol=0, atol=1e-12)
        assert m[2] == -m[0]  # shoulder1_r2 on its constraint
        if m[1] > 1e-3:  # the plane is defined: the model's coordinates come back too
            np.testing.assert_allclose(mp.to_model(mp.to_exo(m)), m, rtol=0, atol=1e-12)


def test_mapping_plane_zero_is_abduction_and_plane_ninety_is_flexion():
    mp = ShoulderMapping(plane_axis=[0, 1, 0], elevation_axis=[-1, 0, 0])  # MoBL's ideal axes
    e, s, _, r, _ = mp.to_model([0.6, 0.0, 0.0, 0.0])
    assert (e, s, r) == pytest.approx((0.0, 0.6, 0.0), abs=1e-12)
    e, s, _, r, _ = mp.to_model([0.0, 0.6, 0.0, 0.0])
    assert (e, s, r) == pytest.approx((np.pi / 2, 0.6, 0.0), abs=1e-12)
    # the arm hanging: the plane is the hint's, the rotation is still exact
    m = mp.to_model([0.0, 0.0, 0.2, 0.0], plane_hint=0.7)
    assert m[0] == pytest.approx(0.7, abs=1e-15) and m[1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(mp.to_exo(m), [0.0, 0.0, 0.2, 0.0], atol=1e-12)


def test_mapping_velocities_match_finite_differences():
    mp = ShoulderMapping()
    rng = np.random.default_rng(1)
    h = 1e-6
    for x in _random_exo_angles(rng, 50):
        m = mp.to_model(x, plane_hint=0.2)
        md = rng.normal(size=5)
        fd = (mp.to_exo(m + h * md) - mp.to_exo(m - h * md)) / (2 * h)
        np.testing.assert_allclose(mp.jacobian(m) @ md, fd, rtol=0, atol=1e-7)
        xd = rng.normal(size=4)
        if m[1] > 1e-2:  # the inverse: model rates (with cd = -ed) that give xd
            np.testing.assert_allclose(mp.jacobian(m) @ mp.model_velocity(m, xd), xd, atol=1e-9)


def test_mapping_is_the_humerus_orientation_mujoco_computes(plant, mujoco):
    m, d, mp = plant.model, plant._data, plant.mapping
    root, hum = m.body("myoarm_r_root").id, m.body("humerus_r").id
    rng = np.random.default_rng(2)
    for x in _random_exo_angles(rng, 20):
        mujoco.mj_resetData(m, d)
        d.qpos[plant._qadr] = mp.to_model(x, plane_hint=0.1)  # girdle at 0: no translation
        mujoco.mj_kinematics(m, d)
        R = d.xmat[root].reshape(3, 3).T @ d.xmat[hum].reshape(3, 3)
        np.testing.assert_allclose(R, mp.P @ _exo_rotation(*x[:3]) @ mp.P.T, atol=1e-12)


def test_torque_mapping_conserves_power(plant):
    """The model's applied generalized forces do the exoskeleton's work on q1, q2, psi, q3."""
    ref = _moving()
    result = plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    d, mp = plant._data, plant.mapping
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    # The exoskeleton's rates of the model's motion, by finite differences of the chart.
    h = 1e-7
    m, md = qpos[plant._qadr], qvel[plant._dadr]
    x = mp.to_exo(m)
    xd = (mp.to_exo(m + h * md) - mp.to_exo(m - h * md)) / (2 * h)
    v = result.torque[-1]
    tau_psi = -plant.axial_stiffness * (x[2] - plant.axial_hold) - plant.axial_damping * xd[2]
    tau_x = np.array([v[0], v[1], tau_psi, v[2]])
    power_model = d.qfrc_applied @ qvel
    assert abs(np.abs(xd).max()) > 0.1  # the arm is moving
    assert power_model == pytest.approx(tau_x @ xd, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(result.data.q[-1], x[[0, 1, 3]], atol=1e-12)


def test_locked_joints_are_gone_and_the_hand_stays_on_the_forearm(plant, mujoco):
    m = plant.model
    names = {m.joint(j).name for j in range(m.njnt)}
    for locked in ("pro_sup_r", "deviation_r", "flexion_r", "mcp2_flexion_r", "cmc_flexion"):
        assert locked not in names
    assert m.nv == 15  # ten girdle hinges, the three shoulder hinges and shoulder1_r2, elbow
    d = plant._data
    ulna, radius, hand = (m.body(b).id for b in ("ulna_r", "radius_r", "lunate_r"))

    def relative():
        return [d.xmat[a].reshape(3, 3).T @ d.xmat[b].reshape(3, 3)
                for a, b in ((ulna, radius), (radius, hand))]  # fmt: skip

    plant.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    before = relative()
    ref = _moving()
    plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    mujoco.mj_kinematics(m, d)
    for a, b in zip(before, relative(), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_cuff_holds_the_axial_rotation(plant):
    ref = _moving()
    plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    psi = plant.mapping.to_exo(plant._data.qpos[plant._qadr])[2]
    assert abs(psi - plant.axial_hold) < 0.05


def test_passive_muscles_flex_the_elbow_so_holding_it_takes_an_extending_torque(
    plant, plant_without_passive
):
    ref = _hold([0.3, 0.2, 0.3])
    held = {}
    for name, p in (("shipped", plant), ("none", plant_without_passive)):
        result = p.run_trial(np.zeros_like(ref.q), ref, STIFF)
        assert np.abs(result.data.e[-100:]).max() < 0.05
        held[name] = result.torque[-100:].mean(axis=0)
    # the flexors' passive moment at a 0.3 rad elbow is about 3 N m
    assert held["shipped"][2] < held["none"][2] - 1.5


def test_closed_loop_trial_tracks_and_repeats(plant):
    ref = Reference.quintic([0.4, 0.3, 0.4], duration=0.4, dt=1e-3)
    first = plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    assert first.data.q.shape == ref.q.shape and np.all(np.isfinite(first.data.q))
    travel = np.array([0.4, 0.3, 0.4])
    assert np.all(np.abs(first.data.e).max(axis=0) < 0.25 * travel)  # zero feedforward
    assert first.saturated_samples == 0
    # the same input twice gives the same trajectory, also on a pickled copy (process pools)
    again = pickle.loads(pickle.dumps(plant)).run_trial(np.zeros_like(ref.q), ref, STIFF)
    np.testing.assert_array_equal(first.data.q, again.data.q)
    np.testing.assert_array_equal(first.torque, again.torque)
    # qdd is the mean acceleration over each sample
    np.testing.assert_allclose(first.data.qdd[:-1] * 1e-3, np.diff(first.data.qd, axis=0))


def test_disturbance_enters_as_the_nominal_arms_torque(plant):
    from exo_ilc.dynamics.rigid_body import mass_matrix

    ref = _hold([0.3, 0.2, 0.3], samples=50)
    eta = np.tile([0.5, -0.3, 0.8], (50, 1))
    tau = mass_matrix(plant.nominal, plant.nominal.workspace(), ref.q[0]) @ eta[0]
    zero = np.zeros_like(ref.q)
    by_eta = plant.run_trial(zero, ref, STIFF, eta=eta)
    by_torque = plant.run_trial(zero, ref, STIFF, eta=0 * eta, tau_patient=np.tile(tau, (50, 1)))
    still = plant.run_trial(zero, ref, STIFF)
    # the same force over the first sample: the same state after it, another than without
    np.testing.assert_allclose(by_eta.data.q[:2], by_torque.data.q[:2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(by_eta.data.qd[1], by_torque.data.qd[1], rtol=0, atol=1e-12)
    assert np.abs(by_eta.data.qd[1] - still.data.qd[1]).max() > 1e-5
    np.testing.assert_array_equal(by_torque.torque[0], still.torque[0])  # v excludes them


def test_tone_spasticity_and_body_mass_change_the_arm(mujoco, plant):
    from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant
    from exo_ilc.sim.myo.model import reference_body_mass

    ref = Reference.quintic([0.0, 0.0, 0.8], duration=0.3, dt=1e-3)
    base = plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    toned = MusculoskeletalPlant(tone={"elbow_extensors": 0.2})
    held = toned.run_trial(np.zeros_like(ref.q), ref, STIFF)
    assert held.torque[-50:, 2].mean() > base.torque[-50:, 2].mean() + 0.2  # extensors resist
    spastic = MusculoskeletalPlant(spasticity={"gain": 5.0, "threshold": 0.0, "delay_ms": 20})
    reflex = spastic.run_trial(np.zeros_like(ref.q), ref, STIFF)
    np.testing.assert_array_equal(reflex.torque[:20], base.torque[:20])  # before the delay
    assert np.abs(reflex.torque[:, 2] - base.torque[:, 2]).max() > 0.1
    heavy = MusculoskeletalPlant(body_mass=2 * reference_body_mass(plant.model))
    hum = plant.model.body("humerus_r").id
    assert heavy.model.body_subtreemass[hum] == pytest.approx(2 * plant.model.body_subtreemass[hum])


def test_muscles_that_cross_locked_joints_only_move_nothing(plant, monkeypatch):
    from exo_ilc.sim import musculoskeletal
    from exo_ilc.sim.myo import model

    ref = Reference.quintic([0.3, 0.2, 0.4], duration=0.3, dt=1e-3)
    slim = plant.run_trial(np.zeros_like(ref.q), ref, STIFF)
    monkeypatch.setattr(model, "_BASE", {})
    monkeypatch.setattr(model, "_idle_tendons", lambda mujoco, m, poses=20: set())
    full = musculoskeletal.MusculoskeletalPlant()
    assert full.model.nu == 63 and plant.model.nu < 63
    result = full.run_trial(np.zeros_like(ref.q), ref, STIFF)
    np.testing.assert_array_equal(result.data.q, slim.data.q)


@pytest.mark.parametrize(
    ("options", "key"),
    [
        ({"passive_scale": -1.0}, "passive_scale"),
        ({"passive_scale": "high"}, "passive_scale"),
        ({"tone": {"shoulder": 1.5}}, "tone.shoulder"),
        ({"tone": {"knee": 0.1}}, "tone.knee"),
        ({"spasticity": {"delay_ms": -5}}, "spasticity.delay_ms"),
        ({"spasticity": {"gain": float("nan")}}, "spasticity.gain"),
        ({"spasticity": {"groups": ["calf"]}}, "spasticity.groups"),
        ({"spasticity": {"speed": 1}}, "spasticity.speed"),
        ({"body_mass": 0.0}, "body_mass"),
    ],
)
def test_bad_options_name_their_key(options, key):
    with pytest.raises(ExoIlcInputError) as info:
        MyoOptions(**options)
    message = str(info.value)
    assert message.startswith(key + ":") and "\n" not in message


def test_without_myosuite_the_plant_says_how_to_install_it(monkeypatch):
    from exo_ilc.sim import musculoskeletal

    real_import = builtins.__import__

    def no_myosuite(name, *args, **kwargs):
        if name.split(".")[0] in ("mujoco", "myo_sim", "myosuite"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_myosuite)
    with pytest.raises(ExoIlcInputError) as info:
        musculoskeletal.MusculoskeletalPlant()
    assert "pip install exo-ilc[myo]" in str(info.value)
    assert "\n" not in str(info.value)
