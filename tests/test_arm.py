"""Arm parameters: frustum formulas against numerical integration, anthropometry."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad

from exo_ilc.arm import (
    arm_from_anthropometry,
    frustum_inertia,
    paper_arm,
    taper_for_com_fraction,
)
from exo_ilc.errors import ExoIlcInputError


def frustum_by_slices(h, r1, r2, rho):
    """Integrate thin disks: an independent route to the frustum's mass properties."""

    def r(z):
        return r1 + (r2 - r1) * z / h

    mass = quad(lambda z: rho * math.pi * r(z) ** 2, 0, h)[0]
    zc = quad(lambda z: rho * math.pi * r(z) ** 2 * z, 0, h)[0] / mass
    axial = quad(lambda z: rho * math.pi * r(z) ** 4 / 2, 0, h)[0]
    # disk about a diameter: m r^2 / 4, shifted by z (parallel axes), then to the centre.
    tr_base = quad(lambda z: rho * math.pi * r(z) ** 2 * (r(z) ** 2 / 4 + z**2), 0, h)[0]
    return mass, zc, axial, tr_base - mass * zc**2


@pytest.mark.parametrize(
    "h,r1,r2,rho",
    [
        (0.3, 0.045, 0.03, 1070),
        (0.4, 0.02, 0.05, 1140),
        (1.0, 0.1, 0.0, 1000),
        (0.2, 0.0, 0.1, 900),
    ],
)
def test_frustum_matches_slice_integration(h, r1, r2, rho):
    f = frustum_inertia(h, r1, r2, rho)
    mass, zc, axial, transverse = frustum_by_slices(h, r1, r2, rho)
    assert f.mass == pytest.approx(mass, rel=1e-12)
    assert f.com == pytest.approx(zc, rel=1e-12)
    assert f.axial == pytest.approx(axial, rel=1e-12)
    assert f.transverse == pytest.approx(transverse, rel=1e-10)


def test_frustum_limits_cylinder_and_cone():
    cyl = frustum_inertia(0.5, 0.1, 0.1, 1000)
    assert cyl.transverse == pytest.approx(cyl.mass * (0.1**2 / 4 + 0.5**2 / 12), rel=1e-14)
    assert cyl.axial == pytest.approx(cyl.mass * 0.1**2 / 2, rel=1e-14)
    cone = frustum_inertia(0.5, 0.1, 0.0, 1000)
    assert cone.transverse == pytest.approx(cone.mass * (3 * 0.01 / 20 + 3 * 0.25 / 80))
    assert cone.com == pytest.approx(0.5 / 4)


@pytest.mark.parametrize("fraction", [0.26, 0.392, 0.436, 0.5, 0.6, 0.74])
def test_taper_puts_mass_centre_at_fraction(fraction):
    ratio = taper_for_com_fraction(fraction)
    f = frustum_inertia(1.0, 1.0, ratio, 1.0)
    assert f.com == pytest.approx(fraction, abs=1e-12)


def test_paper_arm_has_the_papers_masses_and_winter_geometry():
    arm = paper_arm()
    assert arm.masses == pytest.approx((0.0, 1.4, 1.1), abs=1e-12)
    assert arm.upper_arm.length == pytest.approx(0.186 * 1.60)
    assert arm.forearm_hand.length == pytest.approx((0.146 + 0.108) * 1.60)
    # Winter's forearm + hand mass centre: 0.682 of the forearm length from the elbow.
    assert arm.forearm_hand.frustum.com == pytest.approx(0.682 * 0.146 * 1.60)
    assert arm.upper_arm.frustum.com == pytest.approx(0.436 * 0.186 * 1.60)


def test_patient_from_de_leva_and_scaling():
    arm = arm_from_anthropometry(80.0, 1.80, sex="female", table="de_leva")
    assert arm.masses[1] == pytest.approx(0.0255 * 80)
    assert arm.masses[2] == pytest.approx((0.0138 + 0.0056) * 80)
    heavy = arm.scaled(mass_factor=1.2, length_factor=0.9)
    assert np.allclose(heavy.masses, np.array(arm.masses) * 1.2)
    assert heavy.upper_arm.length == pytest.approx(arm.upper_arm.length * 0.9)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"body_mass": -5}, "body mass"),
        ({"height": float("nan")}, "height"),
        ({"table": "dempster"}, "unknown anthropometric table"),
        ({"table": "de_leva"}, "sex"),
        ({"sex": "x"}, "sex"),
    ],
)
def test_bad_anthropometry_input(kwargs, match):
    with pytest.raises(ExoIlcInputError, match=match):
        arm_from_anthropometry(**kwargs)


def test_bad_frustum_input():
    with pytest.raises(ExoIlcInputError, match="height"):
        frustum_inertia(-1, 0.1, 0.1, 1000)
    with pytest.raises(ExoIlcInputError, match="both zero"):
        frustum_inertia(1, 0.0, 0.0, 1000)
    with pytest.raises(ExoIlcInputError, match="0.25 and 0.75"):
        taper_for_com_fraction(0.8)


def test_seven_joint_arm_has_winter_segments_and_the_paper_forearm_hand():
    arm = arm_from_anthropometry(50.0, 1.60, joints=7)
    upper, fore, hand = arm.segments
    assert [s.name for s in arm.segments] == ["upper_arm", "forearm", "hand"]
    assert [s.mass for s in arm.segments] == pytest.approx([0.028 * 50, 0.016 * 50, 0.006 * 50])
    assert [s.length for s in arm.segments] == pytest.approx(
        [0.186 * 1.6, 0.146 * 1.6, 0.108 * 1.6]
    )
    assert fore.com == pytest.approx(0.430 * fore.length)
    # Together, forearm and hand are the paper's body 3: same mass, same mass centre.
    paper = paper_arm().forearm_hand
    assert fore.mass + hand.mass == pytest.approx(paper.mass, rel=1e-14)
    com = (fore.mass * fore.com + hand.mass * (fore.length + hand.com)) / (fore.mass + hand.mass)
    assert com == pytest.approx(paper.com, rel=1e-12)
    assert arm.joint_offsets() == pytest.approx([0, 0, 0, upper.length, 0, fore.length, 0])
    assert arm.masses == pytest.approx([0, 0, upper.mass, 0, fore.mass, 0, hand.mass])


def test_seven_joint_de_leva_hand_mass_centre():
    arm = arm_from_anthropometry(80.0, 1.80, sex="male", table="de_leva", joints=7)
    hand = arm.segments[2]
    assert hand.mass == pytest.approx(0.0061 * 80)
    # de Leva: 79.00 % of wrist -> third metacarpale (86.2 mm of a 1741 mm stature).
    assert hand.com == pytest.approx(0.79 * 86.2 / 1741 * 1.80)


def test_seven_joint_ranges_and_strength():
    arm = arm_from_anthropometry(joints=7)
    deg = {
        n: (round(math.degrees(lim.lower)), round(math.degrees(lim.upper)))
        for n, lim in zip(arm.joint_names, arm.limits, strict=True)
    }
    assert deg == {
        "shoulder_abduction": (-45, 180),
        "shoulder_flexion": (-60, 180),
        "shoulder_internal_rotation": (-90, 70),
        "elbow_flexion": (-5, 150),
        "forearm_pronation": (-80, 80),
        "wrist_flexion": (-70, 80),
        "wrist_radial_deviation": (-30, 20),
    }
    assert [lim.effort for lim in arm.limits] == [40, 40, 20, 30, 5, 6, 6]
    assert all(lim.source for lim in arm.limits)


def test_seven_joint_arm_scales_per_segment():
    arm = arm_from_anthropometry(joints=7)
    patient = arm.scaled(mass_factor=(1.2, 1.0, 0.5), length_factor=(1.0, 0.9, 1.0))
    assert [s.mass for s in patient.segments] == pytest.approx(
        [1.2 * arm.segments[0].mass, arm.segments[1].mass, 0.5 * arm.segments[2].mass]
    )
    assert patient.joint_offsets()[5] == pytest.approx(0.9 * arm.joint_offsets()[5])
    assert patient.source.endswith("scaled: mass x(1.2, 1, 0.5), length x(1, 0.9, 1)")
    with pytest.raises(ExoIlcInputError, match="mass_factor must be one number or 3"):
        arm.scaled(mass_factor=(1.0, 1.0))


@pytest.mark.parametrize("joints", [4, 0, "7"])
def test_only_three_or_seven_joints(joints):
    with pytest.raises(ExoIlcInputError, match="joints must be 3 or 7"):
        arm_from_anthropometry(joints=joints)


def test_limb_refuses_repeated_link_names():
    arm = arm_from_anthropometry(joints=7)
    joints = list(arm.joints)
    joints[1] = replace(joints[1], child="shoulder_fictive_1")
    with pytest.raises(ExoIlcInputError, match="link names repeat"):
        replace(arm, joints=tuple(joints))
