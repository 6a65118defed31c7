"""A body segment as a solid truncated cone (frustum): closed-form mass properties.

:func:`frustum_inertia` gives a frustum's mass, mass centre and central moments;
:func:`taper_for_com_fraction` the taper that puts the mass centre at a given fraction of the
length; :class:`Segment` is one link of an arm, and :func:`frustum_segment` makes one from
an anthropometric table's mass, length and mass-centre position. :func:`scale_segments`
changes masses, lengths and mass centres (a patient's deviation from the table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "Frustum",
    "frustum_inertia",
    "taper_for_com_fraction",
    "Segment",
    "frustum_segment",
    "scale_segments",
]


@dataclass(frozen=True)
class Frustum:
    """Mass properties of a solid truncated cone.

    Attributes
    ----------
    mass : float
        Mass in kg.
    com : float
        Distance of the mass centre from the face of radius ``r_proximal`` (m).
    axial : float
        Moment of inertia about the cone's axis (kg m^2).
    transverse : float
        Moment of inertia about a transverse axis through the mass centre (kg m^2).
    """

    mass: float
    com: float
    axial: float
    transverse: float


def frustum_inertia(height: float, r_proximal: float, r_distal: float, density: float) -> Frustum:
    """Closed-form mass properties of a solid frustum.

    Parameters
    ----------
    height : float
        Length h of the frustum along its axis (m), > 0.
    r_proximal, r_distal : float
        Radii R1 (at z = 0) and R2 (at z = h), >= 0, not both zero.
    density : float
        Density rho (kg/m^3), > 0.

    Returns
    -------
    Frustum
        Mass, mass-centre position and central moments.

    Notes
    -----
    With ``S2 = R1^2 + R1 R2 + R2^2`` and ``S4 = R1^4 + R1^3 R2 + ... + R2^4``:
    ``m = rho pi h S2 / 3``, ``z_c = h (R1^2 + 2 R1 R2 + 3 R2^2) / (4 S2)``,
    ``I_ax = 3 m S4 / (10 S2)`` and
    ``I_tr = 3 m S4 / (20 S2) + 3 m h^2 (R1^4 + 4 R1^3 R2 + 10 R1^2 R2^2 + 4 R1 R2^3 + R2^4)
    / (80 S2^2)``. R1 = R2 gives the cylinder, R2 = 0 the cone.

    Examples
    --------
    >>> f = frustum_inertia(1.0, 0.1, 0.1, 1000.0)
    >>> round(f.transverse / f.mass, 6) == round(0.1**2 / 4 + 1 / 12, 6)
    True
    """
    for name, value in (("height", height), ("density", density)):
        if not (math.isfinite(value) and value > 0):
            raise ExoIlcInputError(f"frustum {name} must be a positive number, got {value!r}")
    for name, value in (("r_proximal", r_proximal), ("r_distal", r_distal)):
        if not (math.isfinite(value) and value >= 0):
            raise ExoIlcInputError(f"frustum {name} must be >= 0, got {value!r}")
    r1, r2, h = r_proximal, r_distal, height
    s2 = r1**2 + r1 * r2 + r2**2
    if s2 == 0:
        raise ExoIlcInputError("frustum radii are both zero: the body has no volume")
    s4 = r1**4 + r1**3 * r2 + r1**2 * r2**2 + r1 * r2**3 + r2**4
    mass = density * math.pi * h * s2 / 3.0
    com = h * (r1**2 + 2 * r1 * r2 + 3 * r2**2) / (4 * s2)
    axial = 0.3 * mass * s4 / s2
    k = r1**4 + 4 * r1**3 * r2 + 10 * r1**2 * r2**2 + 4 * r1 * r2**3 + r2**4
    transverse = 0.15 * mass * s4 / s2 + 3 * mass * h**2 * k / (80 * s2**2)
    return Frustum(mass=mass, com=com, axial=axial, transverse=transverse)


def taper_for_com_fraction(fraction: float) -> float:
    """Radius ratio R2/R1 of a frustum whose mass centre lies at ``fraction`` of its length.

    Parameters
    ----------
    fraction : float
        Mass-centre position from the proximal face as a fraction of the length; a frustum
        can place it anywhere in (0.25, 0.75).

    Returns
    -------
    float
        The ratio r = R2/R1 (< 1 tapers towards the distal end).

    Notes
    -----
    Solves ``(1 + 2 r + 3 r^2) = 4 f (1 + r + r^2)``, i.e.
    ``(3 - 4 f) r^2 + (2 - 4 f) r + (1 - 4 f) = 0`` for its non-negative root.
    """
    if not 0.25 < fraction < 0.75:
        raise ExoIlcInputError(
            f"a frustum's mass centre lies strictly between 0.25 and 0.75 of its length, "
            f"got {fraction!r}"
        )
    a, b, c = 3 - 4 * fraction, 2 - 4 * fraction, 1 - 4 * fraction
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


@dataclass(frozen=True)
class Segment:
    """One real link of the arm, a solid frustum hanging along -z from its proximal joint.

    Attributes
    ----------
    name : str
        Link name in the URDF.
    length : float
        Frustum length (m): proximal joint to distal end.
    r_proximal, r_distal : float
        Radii of the frustum (m).
    density : float
        Density (kg/m^3).
    joint_offset : float
        Distance from the proximal joint to the next joint (m); 0 for the last segment.
    com_offset : float
        Extra distal displacement of the mass centre beyond the frustum's own (m; default 0).
        Models a segment whose mass is distributed unlike a homogeneous frustum (e.g. a
        virtual patient's deviation); the central inertia is kept.
    """

    name: str
    length: float
    r_proximal: float
    r_distal: float
    density: float
    joint_offset: float = 0.0
    com_offset: float = 0.0

    @property
    def com(self) -> float:
        """Mass-centre distance from the proximal joint along the segment (m)."""
        return self.frustum.com + self.com_offset

    @property
    def frustum(self) -> Frustum:
        """Mass properties from :func:`frustum_inertia`."""
        return frustum_inertia(self.length, self.r_proximal, self.r_distal, self.density)

    @property
    def mass(self) -> float:
        """Segment mass (kg)."""
        return self.frustum.mass

    def inertia_tensor(self) -> np.ndarray:
        """Central inertia tensor in the link frame (axis along z), kg m^2."""
        f = self.frustum
        return np.diag([f.transverse, f.transverse, f.axial])


def frustum_segment(
    name: str, length: float, mass: float, com_fraction: float, density: float, offset: float
) -> Segment:
    """The frustum segment of a given mass whose mass centre lies at ``com_fraction``.

    Parameters
    ----------
    name : str
        Link name.
    length : float
        Segment length (m).
    mass : float
        Segment mass (kg).
    com_fraction : float
        Mass-centre position from the proximal joint as a fraction of ``length``.
    density : float
        Density (kg/m^3); with the mass and the taper it sets the radii.
    offset : float
        Distance from the proximal joint to the next joint (m).

    Returns
    -------
    Segment
    """
    ratio = taper_for_com_fraction(com_fraction)
    # m = rho pi h R1^2 (1 + r + r^2) / 3  ->  R1
    r1 = math.sqrt(3 * mass / (density * math.pi * length * (1 + ratio + ratio**2)))
    return Segment(name, length, r1, r1 * ratio, density, offset)


def scale_segments(
    segments, mass_factor=1.0, length_factor=1.0, com_shift=0.0
) -> tuple[tuple[Segment, ...], str]:
    """Segments with masses, lengths and mass centres changed, and a note saying how.

    Parameters
    ----------
    segments : sequence of Segment
        The segments, in the order the factors are given.
    mass_factor : float or sequence
        Factor on each segment's mass (the density is scaled): one for all, or one each.
    length_factor : float or sequence
        Factor on each segment's length and joint offset (the radii are kept), likewise.
    com_shift : float or sequence
        Distal displacement of each mass centre as a fraction of the (scaled) segment
        length, added to :attr:`Segment.com_offset`; the mass centre must stay on the
        segment.

    Returns
    -------
    segments : tuple of Segment
    note : str
        E.g. ``"scaled: mass x1.2, length x(1, 0.9)"``.
    """
    n = len(segments)

    def factors(x, name):
        try:
            v = np.broadcast_to(np.asarray(x, dtype=float), (n,))
        except ValueError as exc:
            raise ExoIlcInputError(f"{name} must be one number or {n}, got {x!r}") from exc
        if not np.all(np.isfinite(v)):
            raise ExoIlcInputError(f"{name} must be finite, got {x!r}")
        return v

    mass, length, shift = (
        factors(mass_factor, "mass_factor"),
        factors(length_factor, "length_factor"),
        factors(com_shift, "com_shift"),
    )
    if not (np.all(mass > 0) and np.all(length > 0)):
        raise ExoIlcInputError("mass_factor and length_factor must be positive")

    def scale(seg: Segment, i: int) -> Segment:
        out = replace(
            seg,
            length=seg.length * length[i],
            joint_offset=seg.joint_offset * length[i],
            density=seg.density * mass[i] / length[i],
            com_offset=seg.com_offset * length[i],
        )
        out = replace(out, com_offset=out.com_offset + shift[i] * out.length)
        if not 0.0 < out.com < out.length:
            raise ExoIlcInputError(
                f"segment {seg.name!r}: com_shift {shift[i]:g} moves the mass centre off "
                f"the segment ({out.com:.4f} m of {out.length:.4f} m)"
            )
        return out

    def fmt(v):
        return f"{v[0]:g}" if np.all(v == v[0]) else "(" + ", ".join(f"{x:g}" for x in v) + ")"

    note = f"scaled: mass x{fmt(mass)}, length x{fmt(length)}"
    if np.any(shift != 0):
        note += f", mass centre +{fmt(shift)} of the length"
    return tuple(scale(seg, i) for i, seg in enumerate(segments)), note
