"""OpenSim models as URDF (exo_ilc.osim, ``exo-ilc urdf --from-osim``), checked against OpenSim.

The model is ``tests/data/arm4.osim``, written by hand in the layout of OpenSim's arm26: a
thorax welded to the ground, a CustomJoint shoulder (three rotations, one of them a linear
function with slope -1 and an intercept, constant translations), a PinJoint elbow with rotated
offset frames, a CustomJoint pronation and a welded hand. The URDF's mass matrix from
Pinocchio (exo_ilc's loader) must equal OpenSim's own (``calcM``) at random poses of the
chosen coordinates, the others locked at their defaults.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.dynamics.rigid_body import ArmModel, gravity, mass_matrix
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.osim import read_osim, write_osim_urdf
from tests.support.sessions import EXO_ILC, env

MODEL = Path(__file__).parent / "data" / "arm4.osim"
CHOICES = [
    ["shoulder_elv", "shoulder_rot", "elbow_flexion", "pro_sup"],
    ["plane_elv", "shoulder_elv", "elbow_flexion"],
]


def _opensim_m_and_gravity(osim, model, chosen, q):
    """OpenSim's mass matrix and gravity torques at the chosen coordinates = q."""
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    u_index = {}
    for name in chosen:  # the mobility of each coordinate: the u it sets
        for other in names:
            coords.get(other).setSpeedValue(state, 0.0)
        coords.get(name).setSpeedValue(state, 1.0)
        u_index[name] = int(np.argmax(state.getU().to_numpy()))
    for other in names:
        coords.get(other).setSpeedValue(state, 0.0)
    for name, value in zip(chosen, q, strict=True):
        coords.get(name).setValue(state, float(value), False)
    model.realizeVelocity(state)
    m = osim.Matrix()
    model.getMatterSubsystem().calcM(state, m)
    full = np.array([[m.get(i, j) for j in range(m.ncol())] for i in range(m.nrow())])
    tau = osim.InverseDynamicsSolver(model).solve(state, osim.Vector(state.getNU(), 0.0))
    idx = [u_index[n] for n in chosen]
    return full[np.ix_(idx, idx)], tau.to_numpy()[idx]


@pytest.mark.parametrize("chosen", CHOICES, ids=["4 joints", "3 joints"])
def test_the_urdf_mass_matrix_equals_opensims(chosen, tmp_path):
    osim = pytest.importorskip("opensim")
    path, model, joints = write_osim_urdf(MODEL, tmp_path / "arm.urdf", chosen)
    assert joints == chosen
    arm = ArmModel.load(path, gravity=(0.0, 0.0, -9.80665))  # the model's gravity magnitude
    assert arm.joint_names == tuple(chosen)
    reference = osim.Model(str(MODEL))
    rng = np.random.default_rng(7)
    worst_m = worst_g = 0.0
    for _ in range(5):
        q = np.array([rng.uniform(*model.coordinates[n][1:3]) for n in chosen])
        m_os, g_os = _opensim_m_and_gravity(osim, reference, chosen, q)
        worst_m = max(worst_m, np.abs(mass_matrix(arm, arm.workspace(), q) - m_os).max())
        worst_g = max(worst_g, np.abs(gravity(arm, arm.workspace(), q) - g_os).max())
    print(f"max |A_pinocchio - M_opensim| {worst_m:.1e} kg m^2, gravity {worst_g:.1e} N m")
    assert worst_m < 1e-9
    assert worst_g < 1e-9  # the URDF is turned so that OpenSim's -y gravity is -z
    # limits: the coordinates' ranges
    lo, hi = model.coordinates[chosen[-1]][1:3]
    assert arm.model.lowerPositionLimit[-1] == lo and arm.model.upperPositionLimit[-1] == hi


@pytest.mark.slow
def test_the_command_writes_a_urdf_the_other_commands_load(tmp_path):
    out = tmp_path / "lab" / "arm.urdf"
    run = subprocess.run(
        [EXO_ILC, "urdf", "--from-osim", str(MODEL), "--out", str(out)]
        + ["--coordinates", "shoulder_elv,elbow_flexion,pro_sup", "--effort", "40,40,5"],
        env=env(),
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    assert "locked at their defaults: plane_elv, shoulder_rot" in run.stdout
    arm = ArmModel.load(out)
    np.testing.assert_array_equal(arm.effort_limit, [40.0, 40.0, 5.0])
    info = subprocess.run(
        [EXO_ILC, "info", "--urdf", str(out)], env=env(), capture_output=True, text=True
    )
    assert info.returncode == 0 and "shoulder_elv, elbow_flexion, pro_sup" in info.stdout


def _edited(tmp_path, old, new, name="bad.osim"):
    text = MODEL.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    "old, new, coords, message",
    [
        ("<?xml version", '<!DOCTYPE x [<!ENTITY a "b">]><?xml version', None, "document type"),
        ("PinJoint", "BallJoint", None, "BallJoint is not"),
        (
            "<coefficients> -1 0.1</coefficients>",
            "<coefficients> 2 0.1</coefficients>",
            "shoulder_elv",
            "slope of 1 or -1",
        ),
        (
            '<LinearFunction name="function">\n                <coefficients> 1 0</coefficients>\n'
            "              </LinearFunction>",
            '<SimmSpline name="function"></SimmSpline>',
            None,
            "SimmSpline is not supported",
        ),
        ("<mass>0.9</mass>", "<mass>heavy</mass>", None, "body 'ulna': <mass> is not"),
        ('Version="40000"', 'Version="30000"', None, "version 30000"),
        (
            "/bodyset/radius</socket_parent>",
            "/bodyset/nobody</socket_parent>",
            None,
            "body 'nobody', which does not exist",
        ),
    ],
)
def test_bad_models_are_refused_with_one_line_and_nothing_written(
    tmp_path, old, new, coords, message
):
    if old == "<?xml version":  # the declaration must stay first: put the DOCTYPE after it
        path = tmp_path / "bad.osim"
        text = MODEL.read_text()
        first, rest = text.split("\n", 1)
        path.write_text(first + '\n<!DOCTYPE x [<!ENTITY a "b">]>\n' + rest)
    else:
        path = _edited(tmp_path, old, new)
    out = tmp_path / "out" / "arm.urdf"
    cmd = [EXO_ILC, "urdf", "--from-osim", str(path), "--out", str(out)]
    if coords:
        cmd += ["--coordinates", coords]
    run = subprocess.run(cmd, env=env(), capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_unknown_coordinates_and_names_are_named(tmp_path):
    model = read_osim(MODEL)
    assert list(model.coordinates) == [
        "plane_elv",
        "shoulder_elv",
        "shoulder_rot",
        "elbow_flexion",
        "pro_sup",
    ]
    with pytest.raises(ExoIlcInputError, match="no coordinate 'wrist'"):
        write_osim_urdf(MODEL, tmp_path / "a.urdf", ["wrist"])
    with pytest.raises(ExoIlcInputError, match="end in .urdf"):
        write_osim_urdf(MODEL, tmp_path / "a.xml")
    with pytest.raises(ExoIlcInputError, match="--effort"):
        write_osim_urdf(MODEL, tmp_path / "a.urdf", ["pro_sup"], effort=[1.0, 2.0])
    assert not list(tmp_path.iterdir())
