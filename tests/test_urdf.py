"""URDF writing, physically validated loading, Pinocchio models of any serial-chain URDF."""

import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from exo_ilc.arm import arm_from_anthropometry, paper_arm
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError
from exo_ilc.urdf import MissingMeshWarning, build_models, default_urdf, load_urdf, write_arm_urdf
from tests.support.robots import ARM_URDF, erd_robots


def test_regenerating_defaults_reproduces_committed_files(tmp_path):
    out = write_arm_urdf(paper_arm(), tmp_path / "exo_arm.urdf")
    assert out.read_bytes() == ARM_URDF.read_bytes()
    for mesh in ("upper_arm.obj", "forearm_hand.obj"):
        assert (tmp_path / "meshes" / mesh).read_bytes() == (
            ARM_URDF.parent / "meshes" / mesh
        ).read_bytes()


def test_urdf_inertials_match_parameters():
    arm = paper_arm()
    urdf = load_urdf(ARM_URDF)
    links = {link.name: link for link in urdf.robot.links}
    for seg in (arm.upper_arm, arm.forearm_hand):
        inertial = links[seg.name].inertial
        assert inertial.mass == pytest.approx(seg.mass, rel=1e-15)
        assert np.allclose(inertial.inertia, seg.inertia_tensor(), rtol=1e-15)
        assert inertial.origin[2, 3] == pytest.approx(-seg.frustum.com)
    assert links["shoulder_fictive"].inertial is None  # body 1 is fictive, m1 = 0


def test_mesh_is_the_frustum():
    arm = paper_arm()
    mesh = yourdfpy.URDF.load(str(ARM_URDF), load_meshes=True, build_scene_graph=True)
    geom = mesh.scene.geometry
    names = [k for k in geom if "upper_arm" in k]
    assert names, list(geom)
    tri = geom[names[0]]
    seg = arm.upper_arm
    zmin, zmax = tri.bounds[:, 2]
    assert zmax == pytest.approx(0.0, abs=1e-9) and zmin == pytest.approx(-seg.length)
    # A 32-gon frustum's volume is a little below the true one.
    assert tri.volume == pytest.approx(seg.mass / seg.density, rel=0.02)


def test_pinocchio_loads_committed_urdf_with_visuals():
    arm = ArmModel.load(ARM_URDF)
    assert arm.joint_names == ("shoulder_abduction", "shoulder_flexion", "elbow_flexion")
    paths = [Path(g.meshPath).name for g in arm.visual_model.geometryObjects]
    assert sorted(paths) == ["forearm_hand.obj", "upper_arm.obj"]
    assert np.allclose(arm.effort_limit, [40, 40, 30])


def _mutate(tmp_path, pattern, repl):
    text = re.sub(pattern, repl, ARM_URDF.read_text(), count=1)
    p = tmp_path / "bad.urdf"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "pattern,repl,match",
    [
        (r'<mass value="[^"]+"/>', '<mass value="-1.0"/>', "mass must be finite and >= 0"),
        (r'izz="[^"]+"', 'izz="-0.5"', "positive semi-definite"),
        (r'izz="[^"]+"', 'izz="0.5"', "triangle inequality"),
        (r'ixy="0.0"', 'ixy="0.02"', "positive semi-definite"),
        (r"<robot ", "<robt ", "not a readable URDF"),
        (r'<child link="upper_arm"/>', '<child link="nowhere"/>', "does not exist"),
    ],
)
def test_unphysical_or_malformed_urdf_is_refused(tmp_path, pattern, repl, match):
    bad = _mutate(tmp_path, pattern, repl)
    with pytest.raises(ExoIlcInputError, match=match):
        load_urdf(bad)
    with pytest.raises(ExoIlcInputError):
        ArmModel.load(bad)


def test_missing_urdf(tmp_path):
    with pytest.raises(ExoIlcInputError, match="not found"):
        load_urdf(tmp_path / "nope.urdf")


_ARM_TEXT = ARM_URDF.read_text()
_NON_FINITE = [
    # (pattern, replacement, owner, field)
    (
        r'(<link name="upper_arm">\s*<inertial>\s*<origin xyz=")0.0',
        r"\1nan",
        "link 'upper_arm'",
        "inertial/origin xyz",
    ),
    (
        r'(<link name="upper_arm">\s*<inertial>\s*<origin xyz="[^"]*" rpy=")0.0',
        r"\1inf",
        "link 'upper_arm'",
        "inertial/origin rpy",
    ),
    (
        r'(<link name="forearm_hand">\s*<inertial>\s*<origin[^>]*>\s*<mass value=")[^"]+',
        r"\1nan",
        "link 'forearm_hand'",
        "inertial/mass value",
    ),
    (r'ixx="[^"]+"', 'ixx="1e999"', "link 'upper_arm'", "inertial/inertia ixx"),
    (
        r'(<joint name="elbow_flexion"[\s\S]*?<origin xyz=")0.0',
        r"\1nan",
        "joint 'elbow_flexion'",
        "origin xyz",
    ),
    (
        r'(<joint name="shoulder_flexion"[\s\S]*?<origin xyz="[^"]*" rpy=")0.0',
        r"\1-inf",
        "joint 'shoulder_flexion'",
        "origin rpy",
    ),
    (
        r'(<joint name="shoulder_abduction"[\s\S]*?<axis xyz=")-1.0',
        r"\1NaN",
        "joint 'shoulder_abduction'",
        "axis xyz",
    ),
    (
        r'(<joint name="elbow_flexion"[\s\S]*?<limit effort=")[^"]+',
        r"\1inf",
        "joint 'elbow_flexion'",
        "limit effort",
    ),
    (
        r'(<joint name="elbow_flexion"[\s\S]*?<limit[^>]*upper=")[^"]+',
        r"\1nan",
        "joint 'elbow_flexion'",
        "limit upper",
    ),
]


@pytest.mark.parametrize("pattern,repl,owner,field", _NON_FINITE, ids=[c[3] for c in _NON_FINITE])
def test_non_finite_numbers_are_refused_naming_link_or_joint_and_field(
    tmp_path, pattern, repl, owner, field
):
    """A NaN or inf in the URDF is refused, naming the link or joint and the field (Pinocchio
    would otherwise drop, e.g., a link's inertia with a NaN origin: 0 kg)."""
    from exo_ilc.dynamics.rodrigues import RodriguesModel

    text, count = re.subn(pattern, repl, _ARM_TEXT, count=1)
    assert count == 1, pattern
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    (tmp_path / "meshes").symlink_to(ARM_URDF.parent / "meshes")
    for load in (load_urdf, ArmModel.load, RodriguesModel.from_urdf):
        with pytest.raises(ExoIlcInputError) as info:
            load(bad)
        message = str(info.value)
        assert owner in message and field in message and "\n" not in message, message


@pytest.mark.slow
def test_urdfdom_says_nothing_before_our_line(tmp_path):
    """The command prints exactly one line: urdfdom's C++ errors do not precede it."""
    import subprocess
    import sys

    text = re.sub(r'(<link name="upper_arm">\s*<inertial>\s*<origin xyz=")0.0', r"\1nan", _ARM_TEXT)
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    exe = str(Path(sys.executable).with_name("exo-ilc"))
    proc = subprocess.run([exe, "info", "--urdf", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"exo-ilc: error: {bad}: link 'upper_arm': inertial/origin xyz = "
        "'nan 0.0 -0.1297536' is not finite"
    ]


def test_serial_chain_of_a_loaded_urdf_refuses_non_finite_poses():
    """A yourdfpy.URDF handed in directly skips load_urdf: the chain checks its own numbers."""
    from exo_ilc.dynamics.chain import serial_chain

    urdf = yourdfpy.URDF.load(str(ARM_URDF), build_scene_graph=False, load_meshes=False)
    joint = next(j for j in urdf.robot.joints if j.name == "elbow_flexion")
    joint.origin = joint.origin.copy()
    joint.origin[1, 3] = np.nan
    with pytest.raises(ExoIlcInputError, match="joint 'elbow_flexion': origin is not finite"):
        serial_chain(urdf)


@pytest.mark.parametrize("kind,nq", [("floating", 7), ("continuous", 2)])
def test_unsupported_joint_is_named_by_its_type(tmp_path, kind, nq):
    """An unsupported joint is named by its own type (floating is not called continuous)."""
    text = _ARM_TEXT.replace(
        '<joint name="shoulder_abduction" type="revolute">',
        f'<joint name="shoulder_abduction" type="{kind}">',
    )
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    (tmp_path / "meshes").symlink_to(ARM_URDF.parent / "meshes")
    with pytest.raises(ExoIlcInputError) as info:
        ArmModel.load(bad)
    message = str(info.value)
    assert f"joint 'shoulder_abduction' is {kind} (nq = {nq}" in message
    other = ({"floating", "continuous"} - {kind}).pop()
    assert other not in message


def test_regenerating_the_seven_joint_arm_reproduces_committed_files(tmp_path):

    committed = default_urdf(joints=7)
    assert committed == ARM_URDF.with_name("exo_arm7.urdf")
    out = write_arm_urdf(arm_from_anthropometry(joints=7), tmp_path / "exo_arm7.urdf")
    assert out.read_bytes() == committed.read_bytes()
    for mesh in ("upper_arm.obj", "forearm.obj", "hand.obj"):
        assert (tmp_path / "meshes" / mesh).read_bytes() == (
            committed.parent / "meshes" / mesh
        ).read_bytes()


def test_seven_joint_urdf_inertials_match_parameters():

    arm = arm_from_anthropometry(joints=7)
    links = {link.name: link for link in load_urdf(default_urdf(joints=7)).robot.links}
    for seg in arm.segments:
        inertial = links[seg.name].inertial
        assert inertial.mass == pytest.approx(seg.mass, rel=1e-15)
        assert np.allclose(inertial.inertia, seg.inertia_tensor(), rtol=1e-15)
        assert inertial.origin[2, 3] == pytest.approx(-seg.com)
    massless = [j.child for j in arm.joints if isinstance(j.child, str)]
    assert massless and all(links[name].inertial is None for name in massless)


PANDA = erd_robots() / "panda_description/urdf/panda.urdf"
# (URDF, tip link or None, joint names from the URDF)
SERIAL = {
    "ur5": (
        erd_robots() / "ur_description/urdf/ur5_robot.urdf",
        None,
        ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")
        + ("wrist_1_joint", "wrist_2_joint", "wrist_3_joint"),
    ),
    "panda": (PANDA, "panda_hand", tuple(f"panda_joint{i}" for i in range(1, 8))),
    "z1": (
        erd_robots() / "z1_description/urdf/z1.urdf",
        None,
        tuple(f"joint{i}" for i in range(1, 7)) + ("jointGripper",),
    ),
}


def _same_dynamics(a: pin.Model, b: pin.Model, seed: int = 0) -> None:
    """RNEA of both models agrees on random states (and so every rigid-body quantity)."""
    da, db = a.createData(), b.createData()
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q, v, acc = rng.uniform(-1, 1, (3, a.nq))
        np.testing.assert_allclose(
            pin.rnea(a, da, q, v, acc), pin.rnea(b, db, q, v, acc), atol=1e-12
        )


@pytest.mark.parametrize("name", SERIAL)
@pytest.mark.slow
def test_example_robot_loads_from_its_own_file_with_its_meshes(name):
    path, tip, joints = SERIAL[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissingMeshWarning)
        built = build_models(path, tip=tip)
    assert built.joint_names == joints
    assert built.missing_meshes == ()
    assert built.collision_model.ngeoms > 0 and built.visual_model.ngeoms > 0
    for geom in built.visual_model.geometryObjects:
        assert geom.meshPath.startswith("/"), geom.meshPath  # resolved to a file
    if tip is None:
        _same_dynamics(built.model, pin.buildModelFromUrdf(str(path)))


def test_branching_tree_is_refused_naming_the_link():
    with pytest.raises(UnsupportedChainError) as info:
        build_models(PANDA)
    message = str(info.value)
    assert "branches at link 'panda_hand'" in message and "\n" not in message


def test_tip_welds_the_joints_off_the_chain_keeping_their_mass():
    full = pin.buildModelFromUrdf(str(PANDA))
    arm = build_models(PANDA, tip="panda_hand", geometry=False)
    assert arm.welded == ("panda_finger_joint1", "panda_finger_joint2")
    assert sum(i.mass for i in arm.model.inertias) == pytest.approx(
        sum(i.mass for i in full.inertias), rel=1e-14
    )


def test_unknown_tip_is_one_line():
    with pytest.raises(ExoIlcInputError, match="tip link 'nope' does not exist"):
        build_models(PANDA, tip="nope")


def test_missing_meshes_leave_the_dynamics_loadable(tmp_path):
    bare = tmp_path / "exo_arm.urdf"
    shutil.copy(ARM_URDF, bare)  # without its meshes folder
    with pytest.warns(
        MissingMeshWarning, match="upper_arm visual: meshes/upper_arm.obj and 1 more"
    ):
        built = build_models(bare)
    assert built.visual_model.ngeoms == 0
    assert built.missing_meshes == (
        "upper_arm visual: meshes/upper_arm.obj",
        "forearm_hand visual: meshes/forearm_hand.obj",
    )
    _same_dynamics(built.model, build_models(ARM_URDF).model)


def test_one_missing_mesh_leaves_the_rest_of_the_geometry(tmp_path):
    path = SERIAL["ur5"][0]
    text = path.read_text().replace("visual/base.dae", "visual/no_such_base.dae")
    copy = tmp_path / "ur5.urdf"
    copy.write_text(text)
    with pytest.warns(MissingMeshWarning):
        built = build_models(copy)
    assert len(built.missing_meshes) == 1 and "no_such_base.dae" in built.missing_meshes[0]
    assert built.visual_model.ngeoms == build_models(path).visual_model.ngeoms - 1


def test_without_geometry_no_mesh_is_looked_up(tmp_path):
    bare = tmp_path / "exo_arm.urdf"
    shutil.copy(ARM_URDF, bare)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        built = build_models(bare, geometry=False)
    assert built.visual_model.ngeoms == 0 and built.missing_meshes == ()


def test_shipped_arms_load_with_their_meshes():
    three, seven = build_models(default_urdf(3)), build_models(default_urdf(7))
    assert three.joint_names == ("shoulder_abduction", "shoulder_flexion", "elbow_flexion")
    assert seven.joint_names == (
        "shoulder_abduction",
        "shoulder_flexion",
        "shoulder_internal_rotation",
        "elbow_flexion",
        "forearm_pronation",
        "wrist_flexion",
        "wrist_radial_deviation",
    )
    assert three.visual_model.ngeoms == 2 and seven.visual_model.ngeoms == 3


_SEVEN = pin.buildModelFromUrdf(str(default_urdf(7)))


def _in_range_states(model: pin.Model, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, (n, model.nq))


def test_seven_joint_mass_matrix_is_symmetric_positive_definite_in_range():
    """Column by column from RNEA (gravity off, no velocity), against CRBA's upper triangle."""
    model = pin.Model(_SEVEN)
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    for q in _in_range_states(model, 200, seed=1):
        mass = np.column_stack([pin.rnea(model, data, q, np.zeros(7), e) for e in np.eye(7)])
        np.testing.assert_allclose(mass, mass.T, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.triu(pin.crba(model, data, q)), np.triu(mass), atol=1e-14)
        assert np.linalg.eigvalsh(mass)[0] > 0, q


def test_seven_joint_shoulder_gimbal_posture_is_singular():
    """At flexion 90 deg the internal-rotation axis lies along the abduction axis."""
    data = _SEVEN.createData()
    q = np.zeros(7)
    q[1], q[3] = np.pi / 2, 0.5
    assert abs(np.linalg.eigvalsh(pin.crba(_SEVEN, data, q))[0]) < 1e-12
    q[1] = np.pi / 4
    assert np.linalg.eigvalsh(pin.crba(_SEVEN, data, q))[0] > 1e-4


def test_seven_joint_gravity_is_well_within_the_torque_limits():
    data = _SEVEN.createData()
    peak = np.max(
        [
            abs(pin.computeGeneralizedGravity(_SEVEN, data, q))
            for q in _in_range_states(_SEVEN, 300, 2)
        ],
        axis=0,
    )
    assert np.all(peak < 0.25 * _SEVEN.effortLimit), peak / _SEVEN.effortLimit
    assert peak[0] > 6.0 and peak[-1] > 0.2  # the whole arm at the shoulder, the hand at the wrist


def test_seven_joint_arm_with_four_joints_at_zero_has_the_paper_arm_gravity():
    """Forearm and hand together carry the paper's forearm + hand mass and mass centre."""
    three = pin.buildModelFromUrdf(str(ARM_URDF))
    d3, d7 = three.createData(), _SEVEN.createData()
    for q in _in_range_states(three, 50, seed=3):
        q7 = np.zeros(7)
        q7[[0, 1, 3]] = q
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(_SEVEN, d7, q7)[[0, 1, 3]],
            pin.computeGeneralizedGravity(three, d3, q),
            atol=1e-12,
        )


@pytest.mark.parametrize(
    "joint,setup,direction",
    [
        ("elbow_flexion", {}, (1, 0, 0)),  # forward
        ("shoulder_internal_rotation", {"elbow_flexion": np.pi / 2}, (0, 1, 0)),  # to the body
        ("forearm_pronation", {"elbow_flexion": np.pi / 2, "wrist_flexion": 0.5}, (0, 0, -1)),
        ("wrist_flexion", {}, (0, 1, 0)),  # towards the palm, which faces the body
        ("wrist_radial_deviation", {}, (1, 0, 0)),  # towards the thumb, forward
    ],
)
def test_seven_joint_positive_directions(joint, setup, direction):
    """Each joint's name says where a small positive step moves the fingertip (right arm)."""
    data = _SEVEN.createData()
    tip = _SEVEN.getFrameId("fingertip")

    def fingertip(q):
        pin.framesForwardKinematics(_SEVEN, data, q)
        return data.oMf[tip].translation.copy()

    q = np.zeros(7)
    for name, value in setup.items():
        q[_SEVEN.getJointId(name) - 1] = value
    step = q.copy()
    step[_SEVEN.getJointId(joint) - 1] += 1e-3
    move = fingertip(step) - fingertip(q)
    assert np.dot(move / np.linalg.norm(move), direction) > 0.9, move


def test_seven_joint_arm_in_memory_is_the_shipped_file():
    """ArmModel.from_parameters builds any LimbParameters without writing a file."""
    arm = ArmModel.from_parameters(arm_from_anthropometry(joints=7))
    assert arm.nq == 7 and arm.urdf_path is None
    assert arm.joint_names == build_models(default_urdf(7), geometry=False).joint_names
    _same_dynamics(arm.model, _SEVEN)
    assert np.allclose(arm.effort_limit, [40, 40, 20, 30, 5, 6, 6])


@pytest.mark.parametrize("name", ["ur5", "z1"])
@pytest.mark.slow
def test_arm_model_loads_an_example_robot_from_its_own_urdf(name):
    from exo_ilc.dynamics.rigid_body import ArmModel

    path, _, joints = SERIAL[name]
    arm = ArmModel.load(path)
    assert tuple(arm.joint_names) == joints and arm.visual_model.ngeoms > 0


def test_arm_model_refuses_a_branching_tree_in_one_line():
    from exo_ilc.dynamics.rigid_body import ArmModel

    with pytest.raises(UnsupportedChainError, match="branches at link 'panda_hand'"):
        ArmModel.load(PANDA)
