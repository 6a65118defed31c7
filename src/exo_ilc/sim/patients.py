"""Virtual patients: what the clinic measures and the arm the patient really has.

A virtual patient has

* what the clinic measures -- sex, body mass and height. The controller's nominal model is
  built from them with an anthropometric table (:func:`exo_ilc.arm.arm_from_anthropometry`,
  de Leva 1996 by default);
* a true arm that deviates from that nominal model, segment by segment (upper arm,
  forearm + hand on the paper's three-joint arm; upper arm, forearm, hand on the seven-joint
  arm, ``Population(joints=7)``): a factor on the segment mass, a factor on the segment length
  and a shift of the mass centre along the segment (a fraction of its length), as
  :meth:`exo_ilc.arm.ArmParameters.scaled` and :meth:`exo_ilc.arm.LimbParameters.scaled`
  apply them;
* optionally an actuator strength: a factor on the effort limits of the exoskeleton's joints
  (the torques are then clipped there).

Stature and body mass by sex (:data:`NHANES_2015_2018`) follow the CDC's anthropometric
reference data: Fryar C.D., Carroll M.D., Gu Q., Afful J., Ogden C.L., *Anthropometric reference
data for children and adults: United States, 2015-2018*, National Center for Health Statistics,
Vital Health Stat 3(46), 2021 (US adults aged 20 and over). The means are approximately those
of that report (men 175.3 cm and 90.6 kg, women 161.3 cm and 77.5 kg); the report tabulates
percentiles rather than standard deviations, so the spreads here (height SD 7.6 cm and 7.0 cm,
body-mass coefficient of variation 0.23 and 0.27) are our approximations of the spread of its
5th-95th percentiles, and the height-mass correlation (0.45) is ours too. Body mass is
log-normal (it is right-skewed), height normal; both are clipped to a plausible adult range.

The segment deviations are ours, stated as coefficients of variation (:class:`Population`):
segment masses 10 % (the residual scatter of regressions of segment mass on body mass is of
that order), segment lengths 3 %, mass-centre positions 2 % of the segment length.

Patient ``i`` of a cohort with seed ``s`` draws everything from its own stream,
``numpy.random.default_rng(numpy.random.SeedSequence(s).spawn(n)[i])``. A child of
``SeedSequence.spawn`` depends only on ``s`` and ``i``, so a patient is the same whatever the
cohort size, the number of workers or the order in which tasks finish. Patients are plain,
picklable data; the models are built where the patient's runs execute.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from exo_ilc.arm import (
    DEFAULT_LIMITS,
    SEVEN_JOINTS,
    ArmParameters,
    LimbParameters,
    arm_from_anthropometry,
)
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "SexStatistics",
    "NHANES_2015_2018",
    "Population",
    "VirtualPatient",
    "draw_patient",
    "draw_patients",
]


@dataclass(frozen=True)
class SexStatistics:
    """Stature and body-mass distribution of one sex.

    Attributes
    ----------
    height_mean, height_sd : float
        Height (m): mean and standard deviation of a normal distribution.
    mass_mean, mass_cv : float
        Body mass (kg): mean and coefficient of variation of a log-normal distribution.
    """

    height_mean: float
    height_sd: float
    mass_mean: float
    mass_cv: float


#: US adults 20 years and over, approximately after Fryar et al. (2021), Vital Health Stat
#: 3(46): the means; the spreads are our approximations (see the module docstring).
NHANES_2015_2018 = {
    "male": SexStatistics(height_mean=1.753, height_sd=0.076, mass_mean=90.6, mass_cv=0.23),
    "female": SexStatistics(height_mean=1.613, height_sd=0.070, mass_mean=77.5, mass_cv=0.27),
}


@dataclass(frozen=True)
class Population:
    """The distributions a cohort is drawn from.

    Attributes
    ----------
    male_fraction : float
        Probability that a patient is male.
    sexes : dict of str to SexStatistics
        Stature and body mass by sex (default :data:`NHANES_2015_2018`).
    height_mass_correlation : float
        Correlation of height and log body mass (ours).
    height_range, mass_range : (float, float)
        Draws are clipped to these (m, kg).
    table : {"de_leva", "winter"}
        Anthropometric table of the nominal model.
    segment_mass_cv : float
        Coefficient of variation of the true segment mass around the table's (log-normal).
    segment_length_cv : float
        Coefficient of variation of the true segment length (log-normal).
    com_shift_sd : float
        Standard deviation of the mass-centre shift, as a fraction of the segment length
        (normal, clipped to +-3 SD).
    strength_cv : float
        Coefficient of variation of the actuator strength (log-normal, mean 1); 0 (default)
        means no torque limit is applied.
    effort_limit : (n,) tuple of float, optional
        Joint torque limits (N m) at strength 1; default the anthropometric arm's own
        (40, 40, 30 N m for three joints; :data:`~exo_ilc.arm.SEVEN_JOINTS` for seven).
    joints : {3, 7}
        The anthropometric arm the patients have (:func:`~exo_ilc.arm.arm_from_anthropometry`):
        3, the paper's (segments upper arm and forearm + hand), or 7 (upper arm, forearm,
        hand).
    """

    male_fraction: float = 0.5
    sexes: dict = field(default_factory=lambda: dict(NHANES_2015_2018))
    height_mass_correlation: float = 0.45
    height_range: tuple = (1.40, 2.10)
    mass_range: tuple = (40.0, 200.0)
    table: str = "de_leva"
    segment_mass_cv: float = 0.10
    segment_length_cv: float = 0.03
    com_shift_sd: float = 0.02
    strength_cv: float = 0.0
    effort_limit: tuple | None = None
    joints: int = 3

    def __post_init__(self):
        if self.joints not in (3, 7):
            raise ExoIlcInputError(f"population joints must be 3 or 7, got {self.joints!r}")
        if self.effort_limit is None:
            limits = DEFAULT_LIMITS if self.joints == 3 else [lim for _, _, lim in SEVEN_JOINTS]
            object.__setattr__(self, "effort_limit", tuple(lim.effort for lim in limits))
        if len(self.effort_limit) != self.joints:
            raise ExoIlcInputError(
                f"population effort_limit: expected {self.joints} numbers (one per joint), "
                f"got {len(self.effort_limit)}"
            )
        if not 0.0 <= self.male_fraction <= 1.0:
            raise ExoIlcInputError(f"population male_fraction {self.male_fraction!r} not in [0, 1]")
        if not -1.0 < self.height_mass_correlation < 1.0:
            raise ExoIlcInputError("population height_mass_correlation must be in (-1, 1)")
        for name in ("segment_mass_cv", "segment_length_cv", "com_shift_sd", "strength_cv"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ExoIlcInputError(f"population {name} {value!r} not in [0, 1]")
        if self.table not in ("de_leva", "winter"):
            raise ExoIlcInputError(f"population table {self.table!r} (de_leva, winter)")
        if set(self.sexes) != {"male", "female"}:
            raise ExoIlcInputError("population sexes: needs statistics for 'male' and 'female'")

    def describe(self) -> dict:
        """Plain-data description (for run records and resume checks)."""
        out = asdict(self)
        out["sexes"] = {k: asdict(v) for k, v in self.sexes.items()}
        out["height_range"] = list(self.height_range)
        out["mass_range"] = list(self.mass_range)
        out["effort_limit"] = list(self.effort_limit)
        if self.joints == 3:  # the paper's arm describes itself as before (cohorts resume)
            del out["joints"]
        return out


@dataclass(frozen=True)
class VirtualPatient:
    """One virtual patient (plain, picklable data).

    Attributes
    ----------
    index : int
        Position in the cohort (0-based).
    sex : {"male", "female"}
    body_mass : float
        kg, as measured.
    height : float
        m, as measured.
    mass_factor, length_factor, com_shift : tuple of float
        Deviation of the true arm from the nominal one, per segment (upper arm, forearm +
        hand; with seven joints upper arm, forearm, hand); see
        :meth:`exo_ilc.arm.ArmParameters.scaled`.
    strength : float or None
        Factor on the effort limits (None: no limit applied).
    effort_limit : (n,) tuple of float or None
        The patient's joint torque limits (N m), ``strength`` times the population's.
    table : str
        Anthropometric table of the nominal model.
    noise_seed : int
        Seed of what varies from trial to trial in this patient's runs (sensor noise,
        random initial offsets, a trial-varying disturbance), if the scenario has any.
    joints : {3, 7}
        The anthropometric arm (:func:`~exo_ilc.arm.arm_from_anthropometry`).
    """

    index: int
    sex: str
    body_mass: float
    height: float
    mass_factor: tuple
    length_factor: tuple
    com_shift: tuple
    strength: float | None = None
    effort_limit: tuple | None = None
    table: str = "de_leva"
    noise_seed: int = 0
    joints: int = 3

    def nominal_parameters(self) -> ArmParameters | LimbParameters:
        """The model the clinic can build: the table's arm for this sex, mass and height."""
        return arm_from_anthropometry(
            self.body_mass, self.height, sex=self.sex, table=self.table, joints=self.joints
        )

    def true_parameters(self) -> ArmParameters | LimbParameters:
        """The patient's real arm: the nominal one with this patient's deviations."""
        return self.nominal_parameters().scaled(
            mass_factor=list(self.mass_factor),
            length_factor=list(self.length_factor),
            com_shift=list(self.com_shift),
        )

    def scenario_override(self) -> dict:
        """Scenario keys (``[arm]``, ``[nonlinear]``) that make a scenario this patient's.

        Returns
        -------
        dict
            To merge on top of a scenario configuration.
        """
        nonlinear = {
            "patient_mass_factor": [float(x) for x in self.mass_factor],
            "patient_length_factor": [float(x) for x in self.length_factor],
            "patient_com_shift": [float(x) for x in self.com_shift],
            "saturate": self.effort_limit is not None,
            "effort_limit": [] if self.effort_limit is None else list(self.effort_limit),
        }
        arm = {
            "body_mass": float(self.body_mass),
            "height": float(self.height),
            "sex": self.sex,
            "table": self.table,
            "joints": self.joints,
            "urdf": "",
        }
        return {"arm": arm, "nonlinear": nonlinear}


def _lognormal(rng: np.random.Generator, mean: float, cv: float, z: float | None = None):
    sigma = math.sqrt(math.log1p(cv * cv))
    z = rng.standard_normal() if z is None else z
    return mean * math.exp(sigma * z - 0.5 * sigma * sigma)  # E = mean


def draw_patient(index: int, rng: np.random.Generator, population: Population) -> VirtualPatient:
    """Draw one patient from its own random stream.

    The draws are made in a fixed order (sex, two height/mass normals, six segment normals,
    one strength normal, the noise seed, then with seven joints three for the hand) whatever
    the options, so that switching e.g. the strength on does not change the other values, and
    patient i of a seven-joint cohort is the person of the three-joint cohort (sex, height,
    body mass, upper arm and forearm deviations, noise seed), with a hand of their own.

    Parameters
    ----------
    index : int
    rng : numpy.random.Generator
        The patient's own stream.
    population : Population

    Returns
    -------
    VirtualPatient
    """
    p = population
    u_sex = rng.random()
    z_h, z_m = rng.standard_normal(2)
    z_seg = rng.standard_normal(6)
    z_strength = rng.standard_normal()
    noise_seed = int(rng.integers(0, 2**63 - 1))
    if p.joints == 7:  # the hand, drawn last: the draws above are the three-joint patient's
        z_hand = rng.standard_normal(3)
        z_seg = np.insert(z_seg, [2, 4, 6], z_hand)  # (upper arm, forearm, hand) x 3
    segments = len(z_seg) // 3
    sex = "male" if u_sex < p.male_fraction else "female"
    s = p.sexes[sex]
    height = float(np.clip(s.height_mean + s.height_sd * z_h, *p.height_range))
    rho = p.height_mass_correlation
    mass = _lognormal(rng, s.mass_mean, s.mass_cv, rho * z_h + math.sqrt(1 - rho * rho) * z_m)
    mass = float(np.clip(mass, *p.mass_range))
    z_mass, z_length, z_com = (z_seg[i * segments : (i + 1) * segments] for i in range(3))
    mass_factor = tuple(_lognormal(rng, 1.0, p.segment_mass_cv, z) for z in z_mass)
    length_factor = tuple(_lognormal(rng, 1.0, p.segment_length_cv, z) for z in z_length)
    com_shift = tuple(float(p.com_shift_sd * np.clip(z, -3.0, 3.0)) for z in z_com)
    strength = limit = None
    if p.strength_cv > 0:
        strength = _lognormal(rng, 1.0, p.strength_cv, z_strength)
        limit = tuple(strength * float(x) for x in p.effort_limit)
    return VirtualPatient(
        index=int(index),
        sex=sex,
        body_mass=mass,
        height=height,
        mass_factor=mass_factor,
        length_factor=length_factor,
        com_shift=com_shift,
        strength=strength,
        effort_limit=limit,
        table=p.table,
        noise_seed=noise_seed,
        joints=p.joints,
    )


def draw_patients(
    n: int, seed: int = 0, population: Population | None = None, start: int = 0
) -> list[VirtualPatient]:
    """Patients ``start .. n-1`` of the cohort with this seed.

    Parameters
    ----------
    n : int
        Cohort size (>= 1).
    seed : int
        Cohort seed (>= 0).
    population : Population, optional
        Default :class:`Population()`.
    start : int
        First index to return (patients before it are not drawn).

    Returns
    -------
    list of VirtualPatient
        Patient ``i`` is drawn from ``SeedSequence(seed).spawn(n)[i]``, so it does not depend
        on ``n``.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ExoIlcInputError(f"number of patients must be a positive integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ExoIlcInputError(f"cohort seed must be a non-negative integer, got {seed!r}")
    population = population or Population()
    children = np.random.SeedSequence(int(seed)).spawn(int(n))
    return [
        draw_patient(i, np.random.default_rng(children[i]), population)
        for i in range(start, int(n))
    ]
