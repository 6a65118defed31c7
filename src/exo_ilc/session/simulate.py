"""A simulated exoskeleton that plays a session's other side through its files only.

:func:`simulate` does, for each trial, what the clinic's exoskeleton does (``docs/session.md``,
*Using it with an exoskeleton*): reads ``DIR/next_feedforward.csv`` (and once
``DIR/reference.csv``, ``DIR/session.json`` for the arm and the config, the controller's model
``DIR/arm/arm.urdf`` and its gains), runs the trial on a simulated patient under the
computed-torque + PD loop, and writes the recorded trial into an inbox folder, where
``exo-ilc session add``, ``watch`` and ``serve`` read trials. Then either it adds the trial
itself (the session's own add, as ``exo-ilc session add`` does) or, ``add=False``, it waits
until a running ``watch`` / ``serve`` has recorded it.

The patient (:func:`build_exoskeleton`):

- ``"rigid"``: the session's arm with a mismatch: the session's own scenario's
  ``[nonlinear]`` keys (the paper's: segment masses +20 %, eta of eq. 19) or a named one of
  :data:`RIGID_MISMATCHES` (the nonlinear robustness scenarios: mass, length and combined
  mismatches, saturation, weak actuators, fatigue, noise);
- ``"myo"``: MyoSuite's MyoArm coupled to the exoskeleton (``myo`` extra), one of
  :data:`MYO_PATIENTS` (default ``myo_passive``).

The controller always runs the session's gains and the session's arm as its model. Options:
a push (an acceleration disturbance on one joint for the middle fifth of one trial, as in
notebook 07) and encoder noise on q (then the trial holds t, q and tau, and the session
derives qd and qdd itself).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import atomic_write_bytes, csv_bytes

__all__ = [
    "RIGID_MISMATCHES",
    "MYO_PATIENTS",
    "PUSH_ACCELERATION",
    "SimulatedExoskeleton",
    "build_exoskeleton",
    "default_inbox",
    "simulate",
]

#: Size of a push (rad/s^2), on the second joint (the first of a one-joint arm).
PUSH_ACCELERATION = 10.0
_RIGID_KEYS = {"nonlinear", "measurement"}


def _named(plant: str) -> tuple[str, ...]:
    from exo_ilc.config.robustness import robustness_scenarios

    return tuple(
        name
        for name, spec in robustness_scenarios().items()
        if spec.plant == plant and (plant != "nonlinear" or set(spec.override) <= _RIGID_KEYS)
    )


#: Named mismatches of the rigid patient: the nonlinear robustness scenarios that change only
#: the patient's arm, actuators or sensors (``scenarios/robustness.toml``).
RIGID_MISMATCHES = _named("nonlinear")
#: Named MyoArm patients (the musculoskeletal robustness scenarios).
MYO_PATIENTS = _named("musculoskeletal")


@dataclass
class SimulatedExoskeleton:
    """The plant, the session's reference and gains, and what the patient is.

    Attributes
    ----------
    plant : Plant
        Runs one trial: the patient under the session's computed torque and PD.
    reference : Reference
        ``DIR/reference.csv``.
    feedback : PDFeedback
        The session's gains.
    joints : tuple of str
    noise : float
        Encoder noise on q (rad, standard deviation; 0: none).
    before_trial : callable or None
        ``before_trial(k, plant)`` (fatigue: the limits of trial k).
    description : str
    root : Path
        The session folder.
    """

    plant: object
    reference: object
    feedback: object
    joints: tuple
    noise: float
    before_trial: Callable | None
    description: str
    root: Path


def _session_files(root: Path):
    """The session's scenario (gains), its arm and its reference, read from its files."""
    from exo_ilc.dynamics.rigid_body import ArmModel
    from exo_ilc.session.create import session_scenario
    from exo_ilc.session.formats import read_session_reference

    try:
        meta = json.loads((root / "session.json").read_bytes())
        arm_name, config = meta["arm"]["urdf"], meta.get("config")
    except (OSError, ValueError, KeyError, TypeError):
        raise ExoIlcInputError(
            f"{root}: not a session (no readable session.json; create it with "
            "`exo-ilc session new`)"
        ) from None
    nominal = ArmModel.load(root / arm_name)
    scenario = session_scenario(root / config if config else None, root / arm_name)
    joints = tuple(meta["arm"].get("joints") or nominal.joint_names)
    ref_path = root / "reference.csv"
    reference = read_session_reference(ref_path, ref_path.read_bytes(), joints)
    return scenario, nominal, reference, joints


def _same_arm(a, b) -> bool:
    """Whether two arms have the same dynamics (mass matrix and gravity at a few poses)."""
    from exo_ilc.dynamics.rigid_body import gravity, mass_matrix

    if a.joint_names != b.joint_names:
        return False
    rng = np.random.default_rng(0)
    da, db = a.workspace(), b.workspace()
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, a.nq)
        if not np.allclose(mass_matrix(a, da, q), mass_matrix(b, db, q), rtol=1e-9, atol=1e-12):
            return False
        if not np.allclose(gravity(a, da, q), gravity(b, db, q), rtol=1e-9, atol=1e-12):
            return False
    return True


def _rigid_patient(scenario, nominal, name: str | None):
    """The patient's arm: the session's arm with the scenario's mismatch applied."""
    from exo_ilc.sim.setup import build_arms

    cfg = scenario.config["nonlinear"]
    mass, length = cfg["patient_mass_factor"], cfg["patient_length_factor"]
    shift = cfg["patient_com_shift"]
    if np.all(np.asarray(length) == 1.0) and np.all(np.asarray(shift) == 0.0):
        if np.ndim(mass) == 0:
            return nominal.with_scaled_masses(float(mass)) if mass != 1.0 else nominal
    arms = build_arms(scenario)  # lengths or mass centres change: rebuilt from the parameters
    if scenario.arm_parameters() is None or not _same_arm(arms.nominal, nominal):
        raise ExoIlcInputError(
            f"--mismatch {name or '(the session config)'}: changes segment lengths or mass "
            "centres, which needs the session's arm to be its config's anthropometric arm; "
            f"this session's arm differs (choose one of the mass mismatches)"
        )
    return arms.patient


def build_exoskeleton(
    root, patient: str = "rigid", mismatch: str | None = None, noise: float | None = None
) -> SimulatedExoskeleton:
    """The simulated exoskeleton of a session, from the session's files.

    Parameters
    ----------
    root : path-like
        The session folder.
    patient : {"rigid", "myo"}
        The session's arm with a mismatch, or MyoSuite's MyoArm (``myo`` extra).
    mismatch : str, optional
        One of :data:`RIGID_MISMATCHES` (rigid; default: the session's own scenario, the
        paper's masses +20 % and eta unless its config says otherwise) or of
        :data:`MYO_PATIENTS` (myo; default ``myo_passive``).
    noise : float, optional
        Encoder noise on q (rad); default the mismatch's ``[measurement] q_noise_sigma``.

    Returns
    -------
    SimulatedExoskeleton
    """
    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.sim.setup import ScenarioArms, build_plant, learning_options

    root = Path(root)
    if patient not in ("rigid", "myo"):
        raise ExoIlcInputError(f"--patient: 'rigid' or 'myo', got {patient!r}")
    names = RIGID_MISMATCHES if patient == "rigid" else MYO_PATIENTS
    if patient == "myo" and mismatch is None:
        mismatch = "myo_passive"
    if mismatch is not None and mismatch not in names:
        raise ExoIlcInputError(
            f"--mismatch: {mismatch!r} is not a {patient} patient (one of {', '.join(names)})"
        )
    if noise is not None and not (math.isfinite(noise) and 0 <= noise <= 0.1):
        raise ExoIlcInputError(f"--noise: a number of radians in [0, 0.1], got {noise!r}")
    scenario, nominal, reference, joints = _session_files(root)
    gains = scenario.feedback()
    if mismatch is not None:  # the patient from the named scenario, the session's gains
        scenario = case_scenario(scenario, mismatch)
    if patient == "rigid":
        arms = ScenarioArms(nominal, _rigid_patient(scenario, nominal, mismatch))
        plant = build_plant(scenario, "nonlinear", arms)
        what = mismatch or "the session's scenario (its [nonlinear] mismatch)"
    else:
        plant = build_plant(scenario, "musculoskeletal", ScenarioArms(nominal, nominal))
        what = f"MyoArm {mismatch}"
    sigma = scenario.config["measurement"]["q_noise_sigma"] if noise is None else noise
    hook = learning_options(scenario, reference).get("before_trial")
    return SimulatedExoskeleton(plant, reference, gains, joints, float(sigma), hook, what, root)


def default_inbox(root) -> Path:
    """The inbox of a session folder ``DIR`` when none is given: ``DIR-inbox`` beside it.

    Parameters
    ----------
    root : path-like
    """
    root = Path(root)
    return root.parent / f"{root.name}-inbox"


def _records(root: Path) -> int:
    folder = root / "records"
    return len(list(folder.glob("[0-9]*.json"))) if folder.is_dir() else 0


def _trial_table(exo: SimulatedExoskeleton, k: int, push: int | None, seed: int):
    """Run trial k on the next feedforward; the trial file's columns and rows."""
    from exo_ilc.session.formats import read_feedforward

    ref, plant, n = exo.reference, exo.plant, len(exo.joints)
    ff_path = exo.root / "next_feedforward.csv"
    ff = read_feedforward(ff_path, ff_path.read_bytes(), exo.joints)
    eta = None
    if push == k:
        own = plant.disturbance(ref.t) if plant.disturbance is not None else 0.0
        extra = np.zeros_like(ref.q)
        window = (ref.t >= 0.4 * ref.duration) & (ref.t <= 0.6 * ref.duration)
        extra[window, 1 if n > 1 else 0] = PUSH_ACCELERATION
        eta = own + extra
    if exo.before_trial is not None:
        exo.before_trial(k, plant)
    result = plant.run_trial(ff.u_ff, ref, exo.feedback, eta=eta)
    d = result.data
    names = [f"{s}{j + 1}" for s in ("q", "qd", "qdd", "tau") for j in range(n)]
    if exo.noise > 0:  # an encoder: noisy q; the session differentiates it
        q = d.q + np.random.default_rng([seed, k]).normal(0.0, exo.noise, d.q.shape)
        cols = ["t", *names[:n], *names[3 * n :]]
        return cols, np.column_stack([d.t, q, result.torque])
    return ["t", *names], np.column_stack([d.t, d.q, d.qd, d.qdd, result.torque])


def simulate(
    root,
    trials: int,
    inbox=None,
    patient: str = "rigid",
    mismatch: str | None = None,
    push: int | None = None,
    noise: float | None = None,
    seed: int = 0,
    add: bool = True,
    timeout: float = 600.0,
    log: Callable[[str], None] = print,
) -> list[Path]:
    """Play ``trials`` trials of the exoskeleton's side of a session, through its files.

    Parameters
    ----------
    root : path-like
        The session folder.
    trials : int
        How many trials, 1 or more.
    inbox : path-like, optional
        Where the trials are written (:func:`default_inbox` when omitted); trial k of the
        session is ``trial_<k>.csv`` (k = 1 + the trials recorded before it), with a
        ``trial_<k>.csv.done`` marker written after it.
    patient, mismatch, noise
        As :func:`build_exoskeleton`.
    push : int, optional
        The session's trial number in which the patient pushes:
        :data:`PUSH_ACCELERATION` rad/s^2 on the second joint from 40 % to 60 % of the
        trial, on top of the plant's own disturbance.
    seed : int
        The encoder noise of trial k is drawn from ``default_rng([seed, k])``.
    add : bool
        True: add each trial to the session itself (the session's add). False: leave it
        to a running ``watch`` or ``serve`` and wait until it is recorded.
    timeout : float
        Without ``add``: seconds to wait for each trial's record.
    log : callable
        Called with one line per trial.

    Returns
    -------
    list of Path
        The trial files written.
    """
    if not (isinstance(trials, int) and trials >= 1):
        raise ExoIlcInputError(f"--trials: a whole number >= 1, got {trials!r}")
    if push is not None and not (isinstance(push, int) and push >= 1):
        raise ExoIlcInputError(f"--push: a trial number >= 1, got {push!r}")
    root = Path(root)
    exo = build_exoskeleton(root, patient, mismatch, noise)
    inbox = default_inbox(root) if inbox is None else Path(inbox)
    inbox.mkdir(parents=True, exist_ok=True)
    session = None
    if add:
        from exo_ilc.session.session import Session

        session = Session.open(root)
    log(f"simulated exoskeleton: {exo.description}; trials go to {inbox}")
    written = []
    for _ in range(trials):
        before = _records(root)
        k = before + 1
        path = inbox / f"trial_{k:03d}.csv"
        if path.exists():
            raise ExoIlcInputError(f"{path}: exists already (another run's trial {k}?)")
        cols, table = _trial_table(exo, k, push, seed)
        atomic_write_bytes(path, csv_bytes(cols, table))
        atomic_write_bytes(inbox / f"{path.name}.done", b"")
        written.append(path)
        pushed = " (the patient pushes)" if push == k else ""
        if session is not None:
            log(session.add(path).message() + pushed)
            continue
        deadline = time.monotonic() + timeout
        while _records(root) <= before:
            if time.monotonic() > deadline:
                raise ExoIlcInputError(
                    f"{path}: not recorded within {timeout:g} s: is `exo-ilc session watch` "
                    f"or `serve` running on --inbox {inbox}?"
                )
            time.sleep(0.2)
        log(f"trial {k}: {path.name} recorded by the session's server{pushed}")
    return written
