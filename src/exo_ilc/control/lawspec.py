"""What a registered law is: its entry, its parameters, what it is built from, its wrappers.

The laws themselves are registered in :mod:`exo_ilc.control.registry` (import them from
there: it fills :data:`REGISTRY`).

Every command (``paper``, ``compare``, ``analyze``, ``study``, sessions, cohorts) builds its
laws here, so a law added once is available everywhere, and a scenario file's ``[law] type``
takes any name of :data:`LAWS` with that law's gains in ``[law.params]``.

A law is built from a :class:`LawContext`: plain data about the problem (feedback gains,
sample time, number of samples) plus *providers*, callables the simulation layer hands in for
laws that need a model of the arm (this package never imports Pinocchio or the simulator),
and from its parameters (:class:`Param`: numbers, names, tables such as the paper's step
schedules), checked here whatever file or section they were read from.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from exo_ilc.checks import check_number, choice
from exo_ilc.control.base import LearningLaw, PDFeedback
from exo_ilc.control.lifted import lifted_closed_loop
from exo_ilc.control.wrappers import AntiWindup, Forgetting
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "LawContext",
    "LawSpec",
    "Param",
    "REGISTRY",
    "register",
    "make_law",
    "check_params",
    "LawWrappers",
]


@dataclass(frozen=True)
class LawContext:
    """What a law may be built from.

    Attributes
    ----------
    feedback : PDFeedback
        The current-trial PD feedback of the scenario (eq. 20).
    dt : float
        Sample time (s).
    n_samples : int
        Samples per trial.
    providers : mapping of str to callable
        Models of the arm supplied by the simulation layer (for example ``"ltv_model"`` or
        ``"torque_map"``); a law that needs one that is missing says so.
    """

    feedback: PDFeedback
    dt: float
    n_samples: int
    providers: Mapping[str, Callable] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.feedback.kp.size)

    def lifted(self):
        """Lifted LTI models of the PD-closed linearized loop, one per joint."""
        return lifted_closed_loop(self.dt, self.feedback.kp, self.feedback.kv, self.n_samples)

    def provider(self, name: str, law: str) -> Callable:
        """The provider called ``name``; an error naming the law when it is missing.

        Parameters
        ----------
        name : str
            Provider name (e.g. ``"patient_model"``).
        law : str
            The law asking (named in the error).
        """
        if name not in self.providers:
            raise ExoIlcInputError(
                f"law {law!r} needs a model of the arm ({name!r}) that only the nonlinear "
                "plant or a session supplies"
            )
        return self.providers[name]


@dataclass(frozen=True)
class Param:
    """One gain or option of a law, as a scenario file may set it.

    Attributes
    ----------
    default : float, str, StepSchedule or None
        Default value; the strings ``"kp"`` and ``"kv"`` stand for the feedback gains (of a
        numeric parameter).
    lo, hi : float
        Allowed range (closed) of each entry.
    per_joint : bool
        Whether a list of one value per joint is accepted besides a single value.
    open_lo : bool
        Whether ``lo`` itself is excluded.
    choices : tuple of str
        When given, the parameter is one of these names (not a number).
    table : callable, optional
        When given, the parameter is a table, checked and converted by
        ``table(value, path, default)`` (:func:`~exo_ilc.control.schedules.schedule_table`:
        a step schedule, keys the table leaves out taken from the default).
    """

    default: object
    lo: float = -math.inf
    hi: float = math.inf
    per_joint: bool = True
    open_lo: bool = False
    choices: tuple[str, ...] = ()
    table: Callable | None = None

    @property
    def numeric(self) -> bool:
        """Whether the parameter is a number (or one per joint), not a name or a table."""
        return not self.choices and self.table is None

    def check(self, value, where: str, n: int):
        """Validate ``value``; returns a float or an (n,) array (a name, a table's object).

        Parameters
        ----------
        value : float, list of float, str or mapping
            The value read from a configuration.
        where : str
            Key path named in the error.
        n : int
            Number of joints (for per-joint values).
        """
        if self.choices:
            return choice(*self.choices)(value, (where,))
        if self.table is not None:
            return self.table(value, (where,), self.default)
        values = value if isinstance(value, list | tuple) else [value]
        if isinstance(value, list | tuple) and (not self.per_joint or len(values) != n):
            want = f"a number or {n} numbers" if self.per_joint else "a number"
            raise ExoIlcInputError(f"{where}: expected {want}, got {value!r}")
        for v in values:
            check_number(v, where, self.lo, self.hi, open_lo=self.open_lo)
        return np.asarray(values, float) if isinstance(value, list | tuple) else float(value)


@dataclass(frozen=True)
class LawSpec:
    """A registered law.

    Attributes
    ----------
    name : str
    summary : str
        One line for help texts and the README.
    build : callable
        ``build(context, params) -> (law, feedback)``; ``params`` are validated values of
        :attr:`params` (defaults filled in).
    params : mapping of str to Param
    linear : bool
        Whether its update is linear in the errors (the lifted analysis applies).
    needs : tuple of str
        Providers it cannot run without (see :class:`LawContext`).
    self_limiting : bool
        Whether it keeps the commanded torques within the actuator limits by itself (it is
        then never wrapped in :class:`~exo_ilc.control.wrappers.AntiWindup`).
    cohort_default : bool
        Whether ``exo-ilc cohort`` runs it when no ``--laws`` are given.
    session_default : bool
        Whether a new session learns with it when no law is named (exactly one law).
    """

    name: str
    summary: str
    build: Callable[[LawContext, dict], tuple[LearningLaw, PDFeedback]]
    params: Mapping[str, Param] = field(default_factory=dict)
    linear: bool = False
    needs: tuple[str, ...] = ()
    self_limiting: bool = False
    cohort_default: bool = False
    session_default: bool = False


#: Name -> LawSpec, in the order tables list them.
REGISTRY: dict[str, LawSpec] = {}


def register(spec: LawSpec) -> LawSpec:
    """Add a law to the registry (a name may be registered once).

    Parameters
    ----------
    spec : LawSpec

    Returns
    -------
    LawSpec
    """
    if spec.name in REGISTRY:
        raise ValueError(f"law {spec.name!r} is registered twice")
    REGISTRY[spec.name] = spec
    return spec


def check_params(name: str, params: Mapping | None, n: int, where: str = "law.params") -> dict:
    """Validated parameters of law ``name`` with defaults filled in.

    Parameters
    ----------
    name : str
        A registered law.
    params : mapping or None
        User values; unknown keys are errors.
    n : int
        Number of joints.
    where : str
        Prefix of error messages (file and key).

    Returns
    -------
    dict
    """
    spec = _spec(name)
    params = dict(params or {})
    unknown = sorted(set(params) - set(spec.params))
    if unknown:
        known = ", ".join(spec.params) or "none"
        raise ExoIlcInputError(
            f"{where}.{unknown[0]}: not a parameter of {name!r} (known: {known})"
        )
    out = {}
    for key, p in spec.params.items():
        out[key] = p.check(params[key], f"{where}.{key}", n) if key in params else p.default
    return out


def _spec(name: str) -> LawSpec:
    if name not in REGISTRY:
        raise ExoIlcInputError(f"unknown law {name!r} (one of {', '.join(REGISTRY)})")
    return REGISTRY[name]


@dataclass(frozen=True)
class LawWrappers:
    """What is put around a law: forgetting and anti-windup.

    A scenario's are its ``[law]`` section's
    (:meth:`~exo_ilc.config.sections.LawSection.wrappers`).

    Attributes
    ----------
    forgetting_rate : float
        Fraction of the feedforward above ``forgetting_cutoff_hz`` forgotten per trial
        (:class:`~exo_ilc.control.wrappers.Forgetting`); 0 = off.
    forgetting_cutoff_hz : float
    anti_windup : {"project", "freeze", "off"}
        With saturating actuators, around every law that is not self-limiting
        (:class:`~exo_ilc.control.wrappers.AntiWindup`); "project" needs the
        ``"trial_torque_map"`` provider and falls back to "freeze" without it.
    saturate : bool
        Whether the actuators saturate (no anti-windup otherwise).
    """

    forgetting_rate: float = 0.0
    forgetting_cutoff_hz: float = 20.0
    anti_windup: str = "project"
    saturate: bool = False

    def apply(self, law: LearningLaw, spec: LawSpec, context: LawContext) -> LearningLaw:
        """``law`` with the wrappers put around it.

        Parameters
        ----------
        law : LearningLaw
        spec : LawSpec
            Its registry entry (self-limiting laws get no anti-windup).
        context : LawContext
            Its ``"trial_torque_map"`` provider, if any, is the anti-windup's projection.

        Returns
        -------
        LearningLaw
        """
        if self.forgetting_rate > 0:
            law = Forgetting(law, self.forgetting_rate, self.forgetting_cutoff_hz)
        if self.saturate and self.anti_windup != "off" and not spec.self_limiting:
            tmap = context.providers.get("trial_torque_map")
            law = AntiWindup(law, self.anti_windup if tmap is not None else "freeze", tmap)
        return law


def make_law(
    name: str,
    context: LawContext,
    params: Mapping | None = None,
    wrappers: LawWrappers | None = None,
):
    """The law called ``name`` and the feedback it runs with: the one place laws are built.

    Parameters
    ----------
    name : str
        One of :data:`LAWS`.
    context : LawContext
    params : mapping, optional
        The law's gains (see its :class:`LawSpec`); defaults where omitted.
    wrappers : LawWrappers, optional
        Forgetting and anti-windup around the law (none by default).

    Returns
    -------
    law : LearningLaw
    feedback : PDFeedback
        Usually ``context.feedback``; the open-loop variant of the paper's law runs without.
    """
    spec = _spec(name)
    values = check_params(name, params, context.n)
    fb = context.feedback
    for key, v in values.items():  # "kp"/"kv" defaults stand for the feedback gains
        if isinstance(v, str) and spec.params[key].numeric:
            values[key] = {"kp": fb.kp, "kv": fb.kv}[v]
    law, feedback = spec.build(context, values)
    if law.name != name:  # e.g. the open-loop variant of the paper's law: a renamed copy
        law = copy.copy(law)
        law.name = name
    if wrappers is not None:
        law = wrappers.apply(law, spec, context)
    return law, feedback
