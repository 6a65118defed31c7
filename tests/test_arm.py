"""Arm parameters: frustum formulas against numerical integration, anthropometry."""

import math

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
