"""The keys a scenario file may hold, each with its check (the one schema).

Every key of ``scenarios/paper.toml`` is here; its value there is the default (the one place
defaults are written). Per-joint keys (:mod:`exo_ilc.config.joints`) are checked for their
length once the arm's number of joints is known (:class:`~exo_ilc.config.scenario.Scenario`).
"""

from __future__ import annotations

import math

from exo_ilc.checks import boolean, choice, number, string, vector, where
from exo_ilc.config.joints import disturbance_table, joint_values, segment_values
from exo_ilc.config.muscles import MUSCLE_GROUPS
from exo_ilc.control.sgn_pdd2 import SgnPDD2Options
from exo_ilc.disturbance import check_terms
from exo_ilc.errors import ExoIlcInputError

__all__ = ["SCHEMA", "PLANTS", "PAPER_LAW_OPTIONS"]

#: The plants a scenario can run on.
PLANTS = ("linearized", "nonlinear", "musculoskeletal")


def _law_params(value, path):
    if not isinstance(value, dict):
        raise ExoIlcInputError(f"{where(path)}: expected a table of the law's gains")
    return value  # checked against the chosen law in Scenario.__post_init__


def _plants(value, path):
    if not isinstance(value, list) or not value:
        raise ExoIlcInputError(f"{where(path)}: expected a non-empty list of plant names")
    for v in value:
        choice(*PLANTS)(v, path)
    if len(set(value)) != len(value):
        raise ExoIlcInputError(f"{where(path)}: a plant is listed twice")
    return value


def _muscle_group(name: str, path) -> str:
    """A muscle group's (or muscle's) name of MyoSuite's arm, checked."""
    known = set(MUSCLE_GROUPS) | {m for g in MUSCLE_GROUPS.values() for m in g}
    if name not in known:
        raise ExoIlcInputError(
            f"{where(path)}: unknown muscle group {name!r} (groups: "
            f"{', '.join(MUSCLE_GROUPS)}, or a muscle's name)"
        )
    return name


def _activations(value, path):
    """A table of muscle group (or muscle, or ``all``) -> constant activation in [0, 1]."""
    if not isinstance(value, dict):
        raise ExoIlcInputError(f"{where(path)}: expected a table of group = activation")
    item = number(0.0, 1.0)
    for k in value:
        if k != "all":
            _muscle_group(str(k), (*path, str(k)))
    return {str(k): item(v, (*path, str(k))) for k, v in value.items()}


def _groups(value, path):
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ExoIlcInputError(f"{where(path)}: expected a list of muscle group names")
    for v in value:
        _muscle_group(v, path)
    return value


def _terms(value, path):
    if not isinstance(value, list):
        raise ExoIlcInputError(f"{where(path)}: expected a list of term tables")
    check_terms(value, where(path))
    return value


#: The paper's law's open choices and their values (``[law]`` keys).
PAPER_LAW_OPTIONS = SgnPDD2Options.choices()


def _law_type(value, path):
    from exo_ilc.control.registry import LAWS

    return choice(*LAWS)(value, path)


_SCHEDULE = {"thresholds": vector(lo=0.0), "values": vector(lo=0.0, allow_nan=True)}

SCHEMA = {
    "run": {
        "iterations": number(1, 100_000, integer=True),
        "duration": number(0.0, 3600.0, open_lo=True),
        "dt": number(0.0, 1.0, open_lo=True),
        "tolerance": number(0.0, 10.0, open_lo=True),
        "stop_at_tolerance": boolean,
        "keep_iterations": vector(lo=1, integer=True, minlen=0),
        "plants": _plants,
        "seed": number(0, 2**63 - 1, integer=True),
    },
    "arm": {
        "body_mass": number(20.0, 250.0),
        "height": number(1.0, 2.3),
        "table": choice("winter", "de_leva"),
        "sex": choice("", "male", "female"),
        "joints": choice(3, 7),
        "urdf": string,
    },
    "reference": {
        "type": choice("quintic", "file"),
        "q_initial": joint_values(-2 * math.pi, 2 * math.pi),
        "q_final": joint_values(-2 * math.pi, 2 * math.pi),
        "file": string,
    },
    "feedback": {
        "kp": joint_values(0.0, 1e6),
        "kv": joint_values(0.0, 1e6),
    },
    "law": {
        "type": _law_type,
        "params": _law_params,
        **{name: choice(*allowed) for name, allowed in PAPER_LAW_OPTIONS.items()},
        "sign_deadband": number(0.0, 1.0),
        "forgetting_rate": number(0.0, 1.0),
        "forgetting_cutoff_hz": number(0.0, 1e4, open_lo=True),
        "max_torque_change": number(0.0, 1e4),
        "M": _SCHEDULE,
        "M1": _SCHEDULE,
        "M2": _SCHEDULE,
    },
    "disturbance": disturbance_table(_terms),  # joint1..jointN or joint names
    "nonlinear": {
        "patient_mass_factor": segment_values(0.1, 10.0),
        "patient_length_factor": segment_values(0.5, 2.0),
        "patient_com_shift": segment_values(-0.5, 0.5),
        "saturate": boolean,
        "effort_limit": joint_values(0.0, 1e4, open_lo=True, optional=True),
        "effort_fatigue": number(0.0, 0.5),
        "anti_windup": choice("freeze", "project", "off"),
        "with_disturbance": boolean,
        "engine": choice("compiled", "pinocchio"),
    },
    "initial_state": {
        "q_offset": joint_values(-1.0, 1.0),
        "offset_sigma": number(0.0, 1.0),
    },
    "measurement": {
        "q_noise_sigma": number(0.0, 1.0),
        "derivative_window": number(0.0, 10.0),
    },
    "disturbance_variation": {
        "scale_spread": number(0.0, 10.0),
        "sine_amplitude": number(0.0, 1e3),
    },
    "patient": {  # exo_ilc.sim.human: the patient's voluntary torque
        "capacity_start": number(0.0, 1.0),
        "capacity_end": number(0.0, 1.0),
        "capacity_trials": number(1, 100_000, integer=True),
        "retention": number(0.0, 1.0, open_lo=True),
        "error_gain": joint_values(0.0, 1e6),
        "velocity_gain": joint_values(0.0, 1e6),
        "lead": number(0.0, 10.0),
        "slacking": number(0.0, 1.0),
        "initial_effort": number(0.0, 1.0),
    },
    "musculoskeletal": {  # exo_ilc.sim.musculoskeletal: MyoSuite's arm as the patient
        "passive_scale": number(0.0, 10.0),
        "tone": _activations,
        "spasticity_gain": number(0.0, 100.0),
        "spasticity_threshold": number(0.0, 10.0),
        "spasticity_delay_ms": number(0.0, 500.0),
        "spasticity_groups": _groups,
        "body_mass": number(0.0, 250.0),
    },
    "patient_model": {  # what newton_ilc learns on (exo_ilc.sim.patient_model)
        "secant_pairs": number(0, 50, integer=True),
        "trust_region": boolean,
    },
    "safety": {
        "max_abs_q": number(0.0, 1e6, open_lo=True),
        "max_abs_qd": number(0.0, 1e6, open_lo=True),
    },
}
