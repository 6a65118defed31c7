"""URDF writing and physically validated loading."""

import re
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from exo_ilc.arm import paper_arm
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.urdf import load_urdf, write_arm_urdf

from .conftest import ARM_URDF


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
