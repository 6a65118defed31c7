"""Parameters of the upper-limb arms (3 and 7 joints): anthropometry, frustums, joint limits.

The paper (Lazarevic et al., section 4) gives only the masses m1 = 0 (fictive body of the
two-axis shoulder), m2 = 1.4 kg (upper arm) and m3 = 1.1 kg (forearm + hand). Those are
exactly Winter's segment mass fractions (0.028 and 0.022) of a 50 kg body, so the default
arm is Winter's 50 kg person; the height (1.60 m) is our assumption, as the paper states no
length. Each real link is a solid truncated cone (frustum) whose taper is chosen so that its
mass centre falls where the anthropometric table puts it, and whose radii follow from the
table's segment density.

Frame convention (all frames parallel to the inertial frame at q = 0): x anterior, y to the
left, z up; the arm hangs straight down at q = 0.

* q1, shoulder abduction/adduction, about the x axis;
* q2, shoulder flexion/extension, about the y axis (axes of q1 and q2 intersect at the
  shoulder);
* q3, elbow flexion/extension, about the y axis, at the lower end of the upper arm.

The seven-joint arm (:class:`LimbParameters`, ``arm_from_anthropometry(joints=7)``) adds
shoulder internal rotation, forearm pronation and wrist flexion and radial deviation, with the
hand its own segment (:data:`SEVEN_JOINTS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.segment import (
    Frustum,
    Segment,
    frustum_inertia,
    frustum_segment,
    scale_segments,
    taper_for_com_fraction,
)

__all__ = [
    "Frustum",
    "frustum_inertia",
    "taper_for_com_fraction",
    "Segment",
    "JointLimits",
    "ArmParameters",
    "JointSpec",
    "LimbParameters",
    "SEVEN_JOINTS",
    "ANTHROPOMETRY",
    "paper_arm",
    "arm_from_anthropometry",
]


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity and effort limits of one joint of a human arm.

    Attributes
    ----------
    lower, upper : float
        Range of motion (rad).
    velocity : float
        Peak joint speed (rad/s).
    effort : float
        Peak joint torque (N m).
    source : str
        Where the numbers come from.
    """

    lower: float
    upper: float
    velocity: float
    effort: float
    source: str = ""


# Ranges of motion: American Academy of Orthopaedic Surgeons (AAOS) normal values
# (shoulder abduction 180 deg, adduction ~ 45 deg across the body, flexion 180 deg,
# extension 60 deg, elbow flexion 150 deg, hyperextension ~ 5 deg). Peak speeds: fast
# voluntary reaching reaches about 10 rad/s at the elbow and somewhat less at the shoulder.
# Peak torques: isometric strength of healthy adults is of order 40-60 N m at the shoulder
# and 30-50 N m at the elbow; we use the lower end, for a 50 kg body.
_AAOS = "AAOS normal range of motion; speed and strength: typical healthy-adult values"
DEFAULT_LIMITS = (
    JointLimits(math.radians(-45), math.radians(180), 8.0, 40.0, _AAOS),
    JointLimits(math.radians(-60), math.radians(180), 8.0, 40.0, _AAOS),
    JointLimits(math.radians(-5), math.radians(150), 10.0, 30.0, _AAOS),
)


# The seven-joint arm (same frames; q = 0 hangs the arm with the forearm neutral: thumb
# forward, palm facing the body). Ranges: AAOS normal values (Greene & Heckman, The Clinical
# Measurement of Joint Motion, AAOS 1994): shoulder internal / external rotation 70 / 90 deg,
# forearm pronation / supination 80 / 80 deg, wrist flexion / extension 80 / 70 deg, radial /
# ulnar deviation 20 / 30 deg; the shoulder and elbow as in DEFAULT_LIMITS. Peak speeds: fast
# voluntary movements, of order 10 rad/s (8 at the shoulder). Peak isometric torques of healthy
# adults are of order 20-40 N m for shoulder rotation, 5-10 N m for forearm rotation and
# 5-15 N m at the wrist (Holzbaur, Murray & Delp 2005, Ann. Biomed. Eng. 33:829, which
# collects the strength data of every upper-limb degree of freedom; Delp, Grierson & Buchanan
# 1996, J. Biomech. 29:1371, for the wrist); we use the lower end, for a 50 kg body.
_AAOS7 = "AAOS normal range of motion (Greene & Heckman 1994); strength: Holzbaur et al. 2005"


def _deg(lower: float, upper: float, speed: float, effort: float) -> JointLimits:
    return JointLimits(math.radians(lower), math.radians(upper), speed, effort, _AAOS7)


SEVEN_JOINTS: tuple[tuple[str, tuple[float, float, float], JointLimits], ...] = (
    # (name = positive direction, axis at q = 0, limits)
    ("shoulder_abduction", (-1.0, 0.0, 0.0), DEFAULT_LIMITS[0]),
    ("shoulder_flexion", (0.0, -1.0, 0.0), DEFAULT_LIMITS[1]),
    # about the upper arm's long axis (up): the flexed forearm swings towards the body
    ("shoulder_internal_rotation", (0.0, 0.0, 1.0), _deg(-90, 70, 8.0, 20.0)),
    ("elbow_flexion", (0.0, -1.0, 0.0), DEFAULT_LIMITS[2]),
    # about the forearm's long axis, at the elbow (the radius turns with the hand)
    ("forearm_pronation", (0.0, 0.0, 1.0), _deg(-80, 80, 10.0, 5.0)),
    # at the wrist: the hand bends towards the palm (which faces the body at q = 0) ...
    ("wrist_flexion", (1.0, 0.0, 0.0), _deg(-70, 80, 10.0, 6.0)),
    # ... and towards the thumb (forward at q = 0)
    ("wrist_radial_deviation", (0.0, -1.0, 0.0), _deg(-30, 20, 10.0, 6.0)),
)
#: Which link each of SEVEN_JOINTS moves: a segment, or a massless link (shared centre).
_SEVEN_CHILDREN = ("shoulder_fictive_1", "shoulder_fictive_2", "upper_arm", "elbow_fictive")
_SEVEN_CHILDREN += ("forearm", "wrist_fictive", "hand")


@dataclass(frozen=True)
class AnthropometricTable:
    """Segment fractions of an anthropometric table.

    Attributes
    ----------
    name : str
        Table name and source.
    upper_arm_mass, forearm_hand_mass : float
        Segment masses as fractions of body mass.
    upper_arm_length, forearm_length, hand_length : float
        Segment lengths as fractions of body height.
    upper_arm_com, forearm_hand_com : float
        Mass-centre position from the proximal joint, as a fraction of the upper-arm and of
        the forearm length respectively.
    upper_arm_density, forearm_hand_density : float
        Segment densities (kg/m^3).
    forearm_mass, hand_mass : float
        Forearm and hand masses as fractions of body mass (the seven-joint arm's segments).
    forearm_com : float
        Forearm mass centre from the elbow, as a fraction of the forearm length.
    hand_com : float
        Hand mass centre from the wrist, as a fraction of the hand length (wrist to
        fingertip, ``hand_length``).
    forearm_density, hand_density : float
        Segment densities (kg/m^3).
    """

    name: str
    upper_arm_mass: float
    forearm_hand_mass: float
    upper_arm_length: float
    forearm_length: float
    hand_length: float
    upper_arm_com: float
    forearm_hand_com: float
    upper_arm_density: float = 1070.0
    forearm_hand_density: float = 1140.0
    forearm_mass: float = 0.0
    hand_mass: float = 0.0
    forearm_com: float = 0.0
    hand_com: float = 0.0
    forearm_density: float = 1130.0
    hand_density: float = 1160.0


def _de_leva(
    sex: str, ua_m, fa_m, ha_m, ua_com, fa_com, ha_com, ua_l, fa_l, ha_l, met3_l
) -> AnthropometricTable:
    # Mass centre of forearm + hand from the elbow, as a fraction of forearm length (the
    # three-joint arm puts the hand's mass centre half-way along the hand).
    com_fh = (fa_m * fa_com * fa_l + ha_m * (fa_l + 0.5 * ha_l)) / (fa_m + ha_m) / fa_l
    return AnthropometricTable(
        name=f"de Leva (1996), {sex}",
        upper_arm_mass=ua_m,
        forearm_hand_mass=fa_m + ha_m,
        upper_arm_length=ua_l,
        forearm_length=fa_l,
        hand_length=ha_l,
        upper_arm_com=ua_com,
        forearm_hand_com=com_fh,
        forearm_mass=fa_m,
        hand_mass=ha_m,
        forearm_com=fa_com,
        # de Leva's hand mass centre is given along wrist -> third metacarpale (met3_l);
        # the seven-joint arm's hand runs to the fingertip (ha_l).
        hand_com=ha_com * met3_l / ha_l,
    )


def _winter() -> AnthropometricTable:
    fa_m, ha_m, fa_com, fh_com, fa_l, ha_l = 0.016, 0.006, 0.430, 0.682, 0.146, 0.108
    # Winter's hand row (mass centre 0.506 of wrist -> knuckle II) uses a shorter hand than
    # the fingertip length 0.108 H; the hand's mass centre is placed so that forearm and hand
    # together have the table's forearm + hand mass centre (0.682 of the forearm length),
    # i.e. 0.0517 H from the wrist, 0.479 of the hand length.
    hand_com = ((fa_m + ha_m) * fh_com * fa_l - fa_m * fa_com * fa_l - ha_m * fa_l) / (ha_m * ha_l)
    return AnthropometricTable(
        name="Winter (2009)",
        upper_arm_mass=0.028,
        forearm_hand_mass=0.022,
        upper_arm_length=0.186,
        forearm_length=fa_l,
        hand_length=ha_l,
        upper_arm_com=0.436,
        forearm_hand_com=fh_com,
        forearm_mass=fa_m,
        hand_mass=ha_m,
        forearm_com=fa_com,
        hand_com=hand_com,
    )


ANTHROPOMETRY: dict[str, AnthropometricTable] = {
    # Winter, Biomechanics and Motor Control of Human Movement, table 4.1 (sex-neutral):
    # masses 0.028 / 0.016 / 0.006 (upper arm / forearm / hand), forearm + hand 0.022;
    # mass centres 0.436 / 0.430 from the proximal joint, forearm + hand 0.682 of the forearm
    # length; densities (Dempster) 1.07 / 1.13 / 1.16 g/cm^3; lengths (figure 4.1) 0.186 /
    # 0.146 / 0.108 H.
    "winter": _winter(),
    # de Leva (1996), adjustments of Zatsiorsky-Seluyanov; lengths as fractions of
    # stature from de Leva's segment lengths (male 1741 mm, female 1735 mm): upper arm
    # 281.7 / 275.1 mm, forearm 268.9 / 264.3 mm, hand 86.2 / 78.0 mm (to the third
    # metacarpale; we extend the hand to the fingertip with Winter's 0.108 H where the
    # frustum needs a length, see arm_from_anthropometry). Hand mass centre 79.00 / 74.74 %
    # of wrist -> third metacarpale.
    "de_leva_male": _de_leva(
        "male", 0.0271, 0.0162, 0.0061, 0.5772, 0.4574, 0.7900, 0.1618, 0.1545, 0.108, 86.2 / 1741
    ),
    "de_leva_female": _de_leva(
        "female", 0.0255, 0.0138, 0.0056, 0.5754, 0.4559, 0.7474, 0.1586, 0.1523, 0.108, 78.0 / 1735
    ),
}


@dataclass(frozen=True)
class ArmParameters:
    """The paper's 3-DOF arm: a massless shoulder body and two frustum links.

    Attributes
    ----------
    upper_arm, forearm_hand : Segment
        Body 2 (upper arm) and body 3 (forearm + hand) of the paper.
    limits : tuple of JointLimits
        Limits of q1 (shoulder abduction), q2 (shoulder flexion), q3 (elbow flexion).
    name : str
        Robot name in the URDF.
    source : str
        How the numbers were obtained.
    gravity : tuple of float
        Gravity vector in the inertial frame (m/s^2).

    Notes
    -----
    Body 1 of the paper is fictive (m1 = 0): the two shoulder joints share one point.
    """

    upper_arm: Segment
    forearm_hand: Segment
    limits: tuple[JointLimits, JointLimits, JointLimits] = DEFAULT_LIMITS
    name: str = "exo_arm"
    source: str = ""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    joint_names: tuple[str, str, str] = field(
        default=("shoulder_abduction", "shoulder_flexion", "elbow_flexion")
    )

    def __post_init__(self):
        for seg in (self.upper_arm, self.forearm_hand):
            _ = seg.frustum  # validates the geometry
            if seg.joint_offset < 0 or seg.joint_offset > seg.length:
                raise ExoIlcInputError(
                    f"segment {seg.name!r}: joint_offset {seg.joint_offset} must lie in "
                    f"[0, length={seg.length}]"
                )
        for name, lim in zip(self.joint_names, self.limits, strict=True):
            if not (lim.lower < lim.upper and lim.velocity > 0 and lim.effort > 0):
                raise ExoIlcInputError(f"joint {name!r}: limits {lim} are not a valid range")

    @property
    def segments(self) -> tuple[Segment, Segment]:
        """The real links: (upper arm, forearm + hand)."""
        return (self.upper_arm, self.forearm_hand)

    @property
    def masses(self) -> tuple[float, float, float]:
        """(m1, m2, m3) in kg, as in the paper's section 4."""
        return (0.0, self.upper_arm.mass, self.forearm_hand.mass)

    def scaled(self, mass_factor=1.0, length_factor=1.0, com_shift=0.0) -> ArmParameters:
        """A copy with segment masses, lengths and mass centres changed (patient mismatch).

        Parameters
        ----------
        mass_factor : float or (2,) sequence
            Factor on the segment masses (the density is scaled), one for both segments or
            one per segment (upper arm, forearm + hand).
        length_factor : float or (2,) sequence
            Factor on the segment lengths (the radii are kept), likewise.
        com_shift : float or (2,) sequence
            Distal displacement of each mass centre as a fraction of the (scaled) segment
            length, added to :attr:`Segment.com_offset`; the mass centre must stay on the
            segment.

        Returns
        -------
        ArmParameters
        """
        (upper, fore), note = scale_segments(
            (self.upper_arm, self.forearm_hand), mass_factor, length_factor, com_shift
        )
        return replace(self, upper_arm=upper, forearm_hand=fore, source=f"{self.source}; {note}")


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint of a generated arm and the link it moves.

    Attributes
    ----------
    name : str
        Joint name in the URDF (it says the positive direction, e.g. ``elbow_flexion``).
    axis : (3,) tuple of float
        Unit joint axis; every frame is parallel to the inertial one at q = 0.
    limits : JointLimits
        Range, speed and strength of the joint.
    child : Segment or str
        The real link (a frustum) the joint carries, or the name of a massless link (the
        next joint shares its centre, as the shoulder's three axes do).
    """

    name: str
    axis: tuple[float, float, float]
    limits: JointLimits
    child: Segment | str


@dataclass(frozen=True)
class LimbParameters:
    """An arm of any number of revolute joints on frustum segments (e.g. the 7-joint arm).

    Attributes
    ----------
    joints : tuple of JointSpec
        The joints from the shoulder out. A joint whose parent link is a segment sits at
        that segment's ``joint_offset`` below the parent joint; one whose parent is massless
        shares the parent joint's centre. The last link is a segment; the URDF's fixed
        ``fingertip`` frame is at its distal end.
    name : str
        Robot name in the URDF.
    source : str
        How the numbers were obtained.
    gravity : tuple of float
        Gravity vector in the inertial frame (m/s^2).
    """

    joints: tuple[JointSpec, ...]
    name: str = "exo_arm7"
    source: str = ""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def __post_init__(self):
        if not self.joints or not isinstance(self.joints[-1].child, Segment):
            raise ExoIlcInputError(f"arm {self.name!r}: the last joint must carry a segment")
        for kind, names in (
            ("joint", [j.name for j in self.joints]),
            (
                "link",
                ["shoulder_base", "fingertip"]
                + [getattr(j.child, "name", j.child) for j in self.joints],
            ),
        ):
            if len(set(names)) != len(names):
                raise ExoIlcInputError(f"arm {self.name!r}: {kind} names repeat: {names}")
        for j in self.joints:
            lim = j.limits
            if not (lim.lower < lim.upper and lim.velocity > 0 and lim.effort > 0):
                raise ExoIlcInputError(f"joint {j.name!r}: limits {lim} are not a valid range")
            if not math.isclose(float(np.linalg.norm(j.axis)), 1.0, abs_tol=1e-12):
                raise ExoIlcInputError(f"joint {j.name!r}: axis {j.axis} is not a unit vector")
        for seg in self.segments:
            _ = seg.frustum  # validates the geometry
            if not 0 <= seg.joint_offset <= seg.length:
                raise ExoIlcInputError(
                    f"segment {seg.name!r}: joint_offset {seg.joint_offset} must lie in "
                    f"[0, length={seg.length}]"
                )

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of q."""
        return tuple(j.name for j in self.joints)

    @property
    def limits(self) -> tuple[JointLimits, ...]:
        """Joint limits, in the order of q."""
        return tuple(j.limits for j in self.joints)

    @property
    def segments(self) -> tuple[Segment, ...]:
        """The real links, from the shoulder out."""
        return tuple(j.child for j in self.joints if isinstance(j.child, Segment))

    @property
    def masses(self) -> tuple[float, ...]:
        """Mass (kg) of the link each joint carries, 0 for a massless one."""
        return tuple(j.child.mass if isinstance(j.child, Segment) else 0.0 for j in self.joints)

    def joint_offsets(self) -> tuple[float, ...]:
        """Distance (m, along the parent segment) from each joint's parent joint to it.

        Returns
        -------
        tuple of float
            0 for the first joint and for a joint whose parent link is massless.
        """
        parents = (None,) + tuple(j.child for j in self.joints[:-1])
        return tuple(p.joint_offset if isinstance(p, Segment) else 0.0 for p in parents)

    def scaled(self, mass_factor=1.0, length_factor=1.0, com_shift=0.0) -> LimbParameters:
        """A copy with segment masses, lengths and mass centres changed (patient mismatch).

        Parameters
        ----------
        mass_factor : float or sequence
            Factor on the segment masses (the density is scaled), one for every segment or
            one per segment (:attr:`segments` order: upper arm, forearm, hand).
        length_factor : float or sequence
            Factor on the segment lengths (the radii are kept), likewise.
        com_shift : float or sequence
            Distal displacement of each mass centre as a fraction of the (scaled) segment
            length; the mass centre must stay on the segment.

        Returns
        -------
        LimbParameters
        """
        new, note = scale_segments(self.segments, mass_factor, length_factor, com_shift)
        by_name = {seg.name: seg for seg in new}
        joints = tuple(
            replace(j, child=by_name[j.child.name]) if isinstance(j.child, Segment) else j
            for j in self.joints
        )
        return replace(self, joints=joints, source=f"{self.source}; {note}")


def arm_from_anthropometry(
    body_mass: float = 50.0,
    height: float = 1.60,
    sex: str | None = None,
    table: str = "winter",
    joints: int = 3,
) -> ArmParameters | LimbParameters:
    """Arm of a specific person from body mass, height and an anthropometric table.

    Parameters
    ----------
    body_mass : float
        Body mass (kg), in [20, 250].
    height : float
        Body height (m), in [1.0, 2.3].
    sex : {None, "male", "female"}
        Needed for de Leva's table; ignored by Winter's.
    table : {"winter", "de_leva"}
        Which table supplies the segment fractions.
    joints : {3, 7}
        3: the paper's arm (:class:`ArmParameters`). 7: shoulder abduction, flexion and
        internal rotation, elbow flexion, forearm pronation, wrist flexion and radial
        deviation (:data:`SEVEN_JOINTS`) on three segments, upper arm, forearm and hand
        (:class:`LimbParameters`, robot name ``exo_arm7``).

    Returns
    -------
    ArmParameters or LimbParameters

    Notes
    -----
    Body 3 (forearm + hand) of the three-joint arm is one frustum from the elbow to the
    fingertip (forearm + hand length); its taper puts the mass centre where the table puts
    that of forearm + hand. The seven-joint arm has a forearm (elbow to wrist) and a hand
    (wrist to fingertip) frustum, each placed by the table's own row; with Winter's table the
    two together have the three-joint arm's mass and mass centre. Radii follow from the mass,
    the length, the taper and the table's density, so the moments of inertia are those of the
    frustum, not the table's radii of gyration.

    The shoulder's three axes meet at one point (a massless pair of links between them). At
    shoulder flexion +-90 deg the internal-rotation axis lies along the abduction axis: the
    mass matrix of the seven-joint arm is singular there (gimbal lock of any three-axis
    shoulder), and ill-conditioned near it.

    Examples
    --------
    >>> arm = arm_from_anthropometry(50.0, 1.60)
    >>> [round(m, 3) for m in arm.masses]
    [0.0, 1.4, 1.1]
    """
    if not (math.isfinite(body_mass) and 20 <= body_mass <= 250):
        raise ExoIlcInputError(f"body mass must be in [20, 250] kg, got {body_mass!r}")
    if not (math.isfinite(height) and 1.0 <= height <= 2.3):
        raise ExoIlcInputError(f"height must be in [1.0, 2.3] m, got {height!r}")
    if table == "winter":
        key = "winter"
    elif table == "de_leva":
        if sex not in ("male", "female"):
            raise ExoIlcInputError(f"de Leva's table needs sex 'male' or 'female', got {sex!r}")
        key = f"de_leva_{sex}"
    else:
        raise ExoIlcInputError(f"unknown anthropometric table {table!r} (winter, de_leva)")
    if sex not in (None, "male", "female"):
        raise ExoIlcInputError(f"sex must be 'male' or 'female', got {sex!r}")
    if joints not in (3, 7):
        raise ExoIlcInputError(f"joints must be 3 or 7, got {joints!r}")
    t = ANTHROPOMETRY[key]
    sex_text = f", {sex}" if sex else ""
    source = f"{t.name}: body mass {body_mass:g} kg, height {height:g} m{sex_text}"
    ua_len = t.upper_arm_length * height
    fa_len = t.forearm_length * height
    fh_len = fa_len + t.hand_length * height
    upper = frustum_segment(
        "upper_arm",
        ua_len,
        t.upper_arm_mass * body_mass,
        t.upper_arm_com,
        t.upper_arm_density,
        ua_len,
    )
    if joints == 7:
        return _seven_joint_arm(t, upper, body_mass, height, source)
    fore = frustum_segment(
        "forearm_hand",
        fh_len,
        t.forearm_hand_mass * body_mass,
        t.forearm_hand_com * fa_len / fh_len,
        t.forearm_hand_density,
        0.0,
    )
    return ArmParameters(upper_arm=upper, forearm_hand=fore, source=source)


def _seven_joint_arm(
    t, upper: Segment, body_mass: float, height: float, source: str
) -> LimbParameters:
    fa_len, ha_len = t.forearm_length * height, t.hand_length * height
    segments = {
        "upper_arm": upper,
        "forearm": frustum_segment(
            "forearm",
            fa_len,
            t.forearm_mass * body_mass,
            t.forearm_com,
            t.forearm_density,
            fa_len,
        ),
        "hand": frustum_segment(
            "hand", ha_len, t.hand_mass * body_mass, t.hand_com, t.hand_density, 0.0
        ),
    }
    joints = tuple(
        JointSpec(name, axis, limits, segments.get(child, child))
        for (name, axis, limits), child in zip(SEVEN_JOINTS, _SEVEN_CHILDREN, strict=True)
    )
    return LimbParameters(joints=joints, name="exo_arm7", source=source)


def paper_arm() -> ArmParameters:
    """The paper's arm: Winter's tables for a 50 kg, 1.60 m body (m2 = 1.4 kg, m3 = 1.1 kg)."""
    return arm_from_anthropometry(50.0, 1.60, table="winter")
