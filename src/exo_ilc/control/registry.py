"""The one law registry: every learning law by name, with its gains and what it needs.

Every command (``paper``, ``compare``, ``analyze``, ``study``, sessions, cohorts) builds its
laws through :func:`make_law`, so a law added once is available everywhere, and a scenario
file's ``[law] type`` takes any name of :data:`LAWS` with that law's gains in
``[law.params]``. ``exo-ilc laws`` lists them. What an entry holds is defined in
:mod:`exo_ilc.control.lawspec`.
"""

from __future__ import annotations

import numpy as np

from exo_ilc.control.assist import AssistForgetting, AssistNormOptimal, AssistOptions
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.constrained import ConstrainedNormOptimal
from exo_ilc.control.increment_ilc import IncrementILC, PatientILC
from exo_ilc.control.laws import PDD2, NoLearning, PDType, PType, QFiltered
from exo_ilc.control.lawspec import (
    REGISTRY,
    LawContext,
    LawSpec,
    LawWrappers,
    Param,
    check_params,
    make_law,
    register,
)
from exo_ilc.control.model_based import Gradient, InverseModel, NormOptimal
from exo_ilc.control.newton import NewtonILC
from exo_ilc.control.schedules import schedule_table
from exo_ilc.control.sgn_pdd2 import PAPER_SCHEDULES, SgnPDD2, SgnPDD2Options

__all__ = [
    "LawContext",
    "LawSpec",
    "LawWrappers",
    "Param",
    "REGISTRY",
    "LAWS",
    "LINEAR_LAWS",
    "SELF_LIMITING_LAWS",
    "DEFAULT_COHORT_LAWS",
    "DEFAULT_SESSION_LAW",
    "register",
    "make_law",
    "check_params",
]


def _paper(c: LawContext, p: dict) -> SgnPDD2:
    options = SgnPDD2Options(**{key: p[key] for key in _PAPER_OPTIONS})
    return SgnPDD2(p["M"], p["M1"], p["M2"], n=c.n, options=options)


_GAIN = Param("kp", lo=0.0, hi=1e6)
_POS = {"lo": 0.0, "open_lo": True}
_PAPER_DEFAULTS = SgnPDD2Options()
_PAPER_OPTIONS = (*SgnPDD2Options.choices(), "sign_deadband")
#: The paper's law's parameters: its open choices (docs/paper-experiment.md), the sign's
#: dead band, and the schedules of eq. (21) as tables ``{thresholds, values}``.
_PAPER_PARAMS = {
    **{
        key: Param(getattr(_PAPER_DEFAULTS, key), per_joint=False, choices=tuple(allowed))
        for key, allowed in SgnPDD2Options.choices().items()
    },
    "sign_deadband": Param(_PAPER_DEFAULTS.sign_deadband, lo=0.0, hi=1.0, per_joint=False),
    **{
        key: Param(schedule, per_joint=False, table=schedule_table)
        for key, schedule in PAPER_SCHEDULES.items()
    },
}

register(
    LawSpec(
        "sgn_pdd2",
        "the paper's sgnPDD2 law (eq. 12, 13, 21)",
        lambda c, p: (_paper(c, p), c.feedback),
        _PAPER_PARAMS,
        cohort_default=True,
    )
)
register(
    LawSpec(
        "sgn_pdd2_open_loop",
        "the paper's law with no current-trial feedback",
        lambda c, p: (_paper(c, p), PDFeedback(np.zeros(c.n), np.zeros(c.n))),
        _PAPER_PARAMS,
    )
)
register(
    LawSpec(
        "pd_feedback_only",
        "PD feedback alone, no learning",
        lambda c, p: (NoLearning(), c.feedback),
    )
)
register(
    LawSpec(
        "p_type",
        "P-type: u+ = u + Gp e",
        lambda c, p: (PType(p["gp"], n=c.n), c.feedback),
        {"gp": _GAIN},
        linear=True,
    )
)
register(
    LawSpec(
        "pd_type",
        "PD-type (Arimoto): u+ = u + Gp e + Gd ed",
        lambda c, p: (PDType(p["gp"], p["gd"], n=c.n), c.feedback),
        {"gp": _GAIN, "gd": Param("kv", lo=0.0, hi=1e6)},
        linear=True,
        cohort_default=True,
    )
)
register(
    LawSpec(
        "pdd2_linear",
        "linear PDD2: u+ = u + Gp e + Gd ed + Gdd edd",
        lambda c, p: (PDD2(p["gp"], p["gd"], p["gdd"], n=c.n, feedback=c.feedback), c.feedback),
        {"gp": _GAIN, "gd": Param("kv", lo=0.0, hi=1e6), "gdd": Param(0.5, lo=0.0, hi=10.0)},
        linear=True,
        cohort_default=True,
    )
)
register(
    LawSpec(
        "q_filtered_pd_type",
        "PD-type followed by a zero-phase low-pass Q",
        lambda c, p: (
            QFiltered(PDType(p["gp"], p["gd"], n=c.n), cutoff_hz=p["cutoff_hz"]),
            c.feedback,
        ),
        {
            "gp": _GAIN,
            "gd": Param("kv", lo=0.0, hi=1e6),
            "cutoff_hz": Param(5.0, hi=1e4, per_joint=False, **_POS),
        },
        linear=True,
    )
)
register(
    LawSpec(
        "norm_optimal",
        "norm-optimal (Amann-Owens) on the nominal lifted model",
        lambda c, p: (NormOptimal(c.lifted(), q=p["q"], r=p["r"]), c.feedback),
        {
            "q": Param(1.0, hi=1e12, per_joint=False, **_POS),
            "r": Param(1e-10, hi=1e12, per_joint=False, **_POS),
        },
        linear=True,
        cohort_default=True,
    )
)
register(
    LawSpec(
        "gradient",
        "gradient ILC, u+ = u + beta P^T e, on the nominal lifted model",
        lambda c, p: (Gradient(c.lifted(), beta=p["beta"]), c.feedback),
        {"beta": Param(None, **_POS)},
        linear=True,
    )
)
register(
    LawSpec(
        "inverse_model",
        "inverse-model ILC, u+ = u + gamma P^-1 e, on the nominal lifted model",
        lambda c, p: (InverseModel(c.lifted(), gamma=p["gamma"]), c.feedback),
        {"gamma": Param(0.9, hi=2.0, per_joint=False, **_POS)},
        linear=True,
    )
)
register(
    LawSpec(
        "q_filtered_inverse_model",
        "inverse-model ILC followed by a zero-phase low-pass Q",
        lambda c, p: (
            QFiltered(InverseModel(c.lifted(), gamma=p["gamma"]), cutoff_hz=p["cutoff_hz"]),
            c.feedback,
        ),
        {
            "gamma": Param(0.9, hi=2.0, per_joint=False, **_POS),
            "cutoff_hz": Param(10.0, hi=1e4, per_joint=False, **_POS),
        },
        linear=True,
        cohort_default=True,
    )
)


def _assist_options(p: dict) -> AssistOptions:
    return AssistOptions(p["band"], p["deadband"], p["initial_assistance"])


# Assist-as-needed laws (control/assist.py). A "torque_map" provider (the simulation layer's,
# on the nonlinear plant) makes "no assistance" mean no robot torque along the reference;
# without one (linearized plant) it means zero feedforward.
_ASSIST = {
    "band": Param(0.05, hi=1.0, per_joint=False, **_POS),
    "deadband": Param(None, lo=0.0, hi=1.0, per_joint=False),
    "initial_assistance": Param(1.0, lo=0.0, hi=1.0, per_joint=False),
}
register(
    LawSpec(
        "aan_forgetting",
        "assist as needed: u+ = f u + Gp dz(e) + Gd dz(e)' (forgetting f < 1, deadband)",
        lambda c, p: (
            AssistForgetting(
                p["gp"],
                p["gd"],
                p["forgetting"],
                _assist_options(p),
                c.providers.get("torque_map"),
                n=c.n,
            ),
            c.feedback,
        ),
        {
            "gp": _GAIN,
            "gd": Param("kv", lo=0.0, hi=1e6),
            "forgetting": Param(0.9, hi=1.0, per_joint=False, **_POS),
            **_ASSIST,
        },
    )
)
register(
    LawSpec(
        "aan_norm_optimal",
        "assist as needed: norm-optimal with an input-energy weight that grows inside the band",
        lambda c, p: (
            AssistNormOptimal(
                c.lifted(),
                q=p["q"],
                r=p["r"],
                growth=p["growth"],
                shrink=p["shrink"],
                omega_min=p["omega_min"],
                omega_max=p["omega_max"],
                options=_assist_options(p),
                torque_map=c.providers.get("torque_map"),
            ),
            c.feedback,
        ),
        {
            "q": Param(1.0, hi=1e12, per_joint=False, **_POS),
            "r": Param(1e-10, hi=1e12, per_joint=False, **_POS),
            "growth": Param(1.3, lo=1.0, hi=100.0, per_joint=False, open_lo=True),
            "shrink": Param(0.5, lo=0.0, hi=0.999, per_joint=False),
            "omega_min": Param(0.01, hi=1e6, per_joint=False, **_POS),
            "omega_max": Param(100.0, hi=1e9, per_joint=False, **_POS),
            **_ASSIST,
        },
    )
)


# --- constrained learning (control/constrained.py) ---
def _constrained(c: LawContext, p: dict):
    tmap = c.providers.get("trial_torque_map")  # None: no limits, plain norm-optimal
    law = ConstrainedNormOptimal(
        c.feedback, c.dt, c.n_samples, tmap, q=p["q"], r=p["r"], margin=p["margin"]
    )
    return law, c.feedback


register(
    LawSpec(
        "constrained_norm_optimal",
        "norm-optimal with the torque limits as QP constraints (OSQP), re-linearized each trial",
        _constrained,
        {
            "q": Param(1.0, hi=1e12, per_joint=False, **_POS),
            "r": Param(1e-5, hi=1e12, per_joint=False, **_POS),
            "margin": Param(0.995, hi=1.0, per_joint=False, **_POS),
        },
        self_limiting=True,
    )
)


def _newton(name: str, adaptive: bool = False, constrained: bool = False):
    """The builder of a Newton-type law (the one place NewtonILC is built)."""

    def build(c: LawContext, p: dict):
        model = c.provider("patient_model", name)(c.feedback, adaptive=adaptive)
        limits = {}
        if constrained:  # without a "trial_torque_map" (no limits) it is newton_ilc
            limits = {
                "torque_map": c.providers.get("trial_torque_map"),
                "feedback": c.feedback,
                "margin": p["margin"],
                "qp_r": p["qp_r"],
            }
        law = NewtonILC(
            model,
            q=p["q"],
            r=p["r"],
            inner_iterations=int(p["inner_iterations"]),
            inner_threshold=p["inner_threshold"],
            name=name,
            **limits,
        )
        return law, c.feedback

    return build


_NEWTON_PARAMS = {
    "q": Param(1.0, hi=1e12, per_joint=False, **_POS),
    "r": Param(1e-8, hi=1e12, per_joint=False, **_POS),
    "inner_iterations": Param(8, lo=1, hi=50, per_joint=False),
    "inner_threshold": Param(1e-2, hi=10.0, per_joint=False, **_POS),
}
register(
    LawSpec(
        "newton_ilc",
        "Newton-type ILC: norm-optimal on the patient's arm identified from the trials and "
        "re-linearized along the last one",
        _newton("newton_ilc"),
        _NEWTON_PARAMS,
        needs=("patient_model",),
    )
)
register(
    LawSpec(
        "newton_ilc_adaptive_ct",
        "newton_ilc, and the identified arm also replaces the computed-torque model",
        _newton("newton_ilc_adaptive_ct", adaptive=True),
        _NEWTON_PARAMS,
        needs=("patient_model",),
    )
)


register(
    LawSpec(
        "constrained_newton_ilc",
        "newton_ilc whose step is a sparse QP (OSQP) with the torque limits on the "
        "re-linearized coupled closed loop; newton_ilc where the actuators have no limits",
        _newton("constrained_newton_ilc", constrained=True),
        {
            **_NEWTON_PARAMS,
            "margin": Param(0.995, hi=1.0, per_joint=False, **_POS),
            "qp_r": Param(1e-5, hi=1e12, per_joint=False, **_POS),
        },
        needs=("patient_model",),
        self_limiting=True,
    )
)


# --- learning an unknown patient (control/increment_ilc.py) ---
def _increment(c: LawContext, p: dict) -> tuple[IncrementILC, PDFeedback]:
    law = IncrementILC(
        c.provider("linearize", "increment_ilc"),
        c.feedback,
        c.dt,
        c.n_samples,
        rho=p["rho"],
        knots=int(p["knots"]),
        prior_weight=p["prior_weight"],
        smoothness=p["smoothness"],
        forgetting=p["forgetting"],
        cutoff=p["cutoff"] or None,
        history=c.providers.get("session_trials"),
        secant_pairs=int(p["secant_pairs"]),
    )
    return law, c.feedback


register(
    LawSpec(
        "increment_ilc",
        "norm-optimal on the patient's increment (d tau = M dqdd + C dqd + K dq, time-varying) "
        "fitted from the trials and the exoskeleton's own controller",
        _increment,
        {
            "rho": Param(3e-3, hi=1e6, per_joint=False, **_POS),
            "knots": Param(5, lo=1, hi=100, per_joint=False),
            "prior_weight": Param(1e-3, hi=1e6, per_joint=False, **_POS),
            "smoothness": Param(1e-3, lo=0.0, hi=1e6, per_joint=False),
            "forgetting": Param(1.0, hi=1.0, per_joint=False, **_POS),
            "cutoff": Param(0.0, lo=0.0, hi=1e4, per_joint=False),
            "secant_pairs": Param(1, lo=0, hi=20, per_joint=False),
        },
        needs=("linearize",),
    )
)

_INCREMENT_PARAMS = dict(REGISTRY["increment_ilc"].params)


def _patient(c: LawContext, p: dict):
    def newton():  # built when first needed (a session that left it behind never builds it)
        return _newton("patient_ilc")(c, {**p, "r": p["newton_r"]})[0]

    increment, _ = _increment(c, p)
    memory = c.providers.get("law_memory")
    prediction = c.providers.get("last_prediction")
    law = PatientILC(newton, increment, p["rigid_residual"], memory=memory, prediction=prediction)
    return law, c.feedback


register(
    LawSpec(
        "patient_ilc",
        "newton_ilc while a rigid arm explains how the trials differ, increment_ilc otherwise "
        "(any patient: rigid, musculoskeletal, with tone)",
        _patient,
        {
            **_INCREMENT_PARAMS,
            "newton_r": Param(1e-8, hi=1e12, per_joint=False, **_POS),
            "q": Param(1.0, hi=1e12, per_joint=False, **_POS),
            "inner_iterations": Param(8, lo=1, hi=50, per_joint=False),
            "inner_threshold": Param(1e-2, hi=10.0, per_joint=False, **_POS),
            "rigid_residual": Param(0.2, hi=1e6, per_joint=False, **_POS),
        },
        needs=("patient_model", "linearize"),
        session_default=True,
    )
)

#: Every law name, in table order.
LAWS = tuple(REGISTRY)
#: The laws whose update is linear in the errors (lifted analysis applies).
LINEAR_LAWS = tuple(name for name, spec in REGISTRY.items() if spec.linear)
#: The laws that keep within the torque limits by themselves (never wrapped in anti-windup).
SELF_LIMITING_LAWS = tuple(name for name, spec in REGISTRY.items() if spec.self_limiting)
#: The laws ``exo-ilc cohort`` runs by default: the paper's law, the classical Arimoto PD-type,
#: the linear PDD2, norm-optimal and the Q-filtered inverse model (the model-free and
#: model-based laws that reach the tolerance on the mismatched nonlinear arm in ``compare``).
DEFAULT_COHORT_LAWS = tuple(name for name, spec in REGISTRY.items() if spec.cohort_default)
#: The law a new session learns with when none is named.
DEFAULT_SESSION_LAW = next(name for name, spec in REGISTRY.items() if spec.session_default)
