"""Any-URDF arms: what cannot drive a session is refused when the arm is loaded, naming the
file and the joint; long chains and a ROS package's layout load."""

from __future__ import annotations

import re
import shutil
import warnings

import pytest

from exo_ilc.cli import main
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.urdf import build_models
from tests.support.robots import ARM_URDF
from tests.support.sessions import synthetic_trial, write_reference

ELBOW_LIMIT = r'<limit effort="30.0" velocity="10.0" lower="[^"]+" upper="[^"]+"/>'


def _arm(tmp_path, pattern, repl, flags=0):
    text, n = re.subn(pattern, repl, ARM_URDF.read_text(), count=1, flags=flags)
    assert n == 1, pattern
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    shutil.copytree(ARM_URDF.parent / "meshes", tmp_path / "meshes", dirs_exist_ok=True)
    return path


LAST_LINK = r'(<link name="forearm_hand">.*?)<inertial>.*?</inertial>'


@pytest.mark.parametrize(
    "pattern, repl, flags, words",
    [
        (LAST_LINK, r"\1", re.S, "joint 'elbow_flexion' moves no mass"),
        (
            r'(<link name="forearm_hand">.*?<mass value=")[^"]+(".*?<inertia )[^/]+/>',
            r'\g<1>0\2ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',
            re.S,
            "joint 'elbow_flexion' moves no mass",
        ),
        (
            ELBOW_LIMIT,
            '<limit effort="30.0" velocity="10.0" lower="2.6" upper="-0.08"/>',
            0,
            "joint 'elbow_flexion': <limit> lower 2.6 must be below upper -0.08",
        ),
        (ELBOW_LIMIT, '<limit effort="0" velocity="10.0" lower="0" upper="2"/>', 0,
         "joint 'elbow_flexion': <limit> effort must be > 0, got 0"),
        (ELBOW_LIMIT, '<limit effort="-5" velocity="10.0" lower="0" upper="2"/>', 0,
         "joint 'elbow_flexion': <limit> effort must be > 0, got -5"),
        (ELBOW_LIMIT, '<limit effort="30" velocity="0" lower="0" upper="2"/>', 0,
         "joint 'elbow_flexion': <limit> velocity must be > 0, got 0"),
    ],
)  # fmt: skip
def test_an_arm_that_cannot_be_driven_is_refused_naming_file_and_joint(
    tmp_path, capsys, pattern, repl, flags, words
):
    path = _arm(tmp_path, pattern, repl, flags)
    with pytest.raises(ExoIlcInputError) as err:
        ArmModel.load(path)
    assert str(path) in str(err.value) and words in str(err.value), err.value
    assert main(["info", "--urdf", str(path)]) == 2
    out = capsys.readouterr().err.strip().splitlines()
    assert len(out) == 1 and words in out[0], out


@pytest.mark.slow
def test_a_chain_with_thousands_of_fixed_links_after_it_loads(tmp_path):
    extra = "".join(
        f'<link name="x{i}"/><joint name="jx{i}" type="fixed"><parent link="'
        f'{"fingertip" if i == 0 else f"x{i - 1}"}"/><child link="x{i}"/></joint>'
        for i in range(3000)
    )
    path = _arm(tmp_path, r"</robot>", extra + "</robot>")
    arm = ArmModel.load(path)
    assert arm.model.nv == 3


def test_a_ros_package_layout_makes_a_session_with_its_meshes(tmp_path):
    pkg = tmp_path / "my_arm"
    (pkg / "urdf").mkdir(parents=True)
    shutil.copytree(ARM_URDF.parent / "meshes", pkg / "meshes")
    text = ARM_URDF.read_text().replace('filename="meshes/', 'filename="../meshes/')
    (pkg / "urdf" / "arm.urdf").write_text(text)
    ref = tmp_path / "ref.csv"
    write_reference(ref, 0.5)
    argv = ["session", "new", str(tmp_path / "S"), "--reference", str(ref)]
    assert main([*argv, "--urdf", str(pkg / "urdf" / "arm.urdf")]) == 0
    copy = tmp_path / "S" / "arm"
    assert sorted(p.name for p in (copy / "meshes").iterdir()) == [
        "forearm_hand.obj",
        "upper_arm.obj",
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no mesh left out
        models = build_models(copy / "arm.urdf")
    assert models.missing_meshes == ()
    from exo_ilc.session.session import Session

    s = Session.open(tmp_path / "S")
    s.add(synthetic_trial(s, tmp_path / "t1.csv"))
    assert len(s.records()) == 1


@pytest.mark.parametrize("where", ["package_folder", "ros_package_path"])
def test_package_meshes_are_copied_into_the_session(tmp_path, monkeypatch, where):
    """``package://my_arm/meshes/...`` meshes go into the session: it plays them without the
    package (moved away, no ROS paths)."""
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    ws = tmp_path / "ws"
    pkg = ws / "my_arm"
    shutil.copytree(ARM_URDF.parent / "meshes", pkg / "meshes")
    text = ARM_URDF.read_text().replace('filename="meshes/', 'filename="package://my_arm/meshes/')
    assert "package://my_arm/meshes/upper_arm.obj" in text
    urdf = (pkg / "urdf" if where == "package_folder" else tmp_path / "robot") / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(text)
    if where == "ros_package_path":
        monkeypatch.setenv("ROS_PACKAGE_PATH", str(ws))
    ref = tmp_path / "ref.csv"
    write_reference(ref, 0.5)
    argv = ["session", "new", str(tmp_path / "S"), "--reference", str(ref)]
    assert main([*argv, "--urdf", str(urdf)]) == 0
    shutil.rmtree(ws)  # the package is gone: the session has its own copies
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    copy = tmp_path / "S" / "arm"
    assert sorted(p.name for p in (copy / "my_arm" / "meshes").iterdir()) == [
        "forearm_hand.obj",
        "upper_arm.obj",
    ]
    assert (copy / "my_arm/meshes/upper_arm.obj").read_bytes() == (
        ARM_URDF.parent / "meshes/upper_arm.obj"
    ).read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no mesh left out
        models = build_models(copy / "arm.urdf")
    assert models.missing_meshes == ()
    assert "package://" not in (copy / "arm.urdf").read_text()
