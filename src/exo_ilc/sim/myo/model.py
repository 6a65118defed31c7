"""The MyoArm as the exoskeleton wears it: loaded, locked, and with the patient's options.

:func:`load_myoarm` builds MyoSuite's ``myoarm_r`` (``myo_sim.load_spec``) with:

* the wrist, the fingers and forearm pronation locked (their hinges removed from the model:
  the bodies are welded to their parents at the model's zero pose, as an orthosis holds
  them); the shoulder's clavicle and scapula hinges stay and follow ``shoulder_elv``
  through the model's own equality constraints;
* contacts off (the cuffs and the arm touch nothing in a reach);
* the options of :class:`MyoOptions` applied to the compiled model: the passive muscle
  force scaled (MuJoCo's ``fpmax``, the passive force at ``lmax`` relative to the peak
  force, is linear in the passive force) and every arm segment's mass and inertia scaled
  to a body mass.

The compiled base model is built once per process (about 2 s) and copied for each plant.
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from exo_ilc.config.muscles import MUSCLE_GROUPS
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "SHOULDER_JOINTS",
    "MyoOptions",
    "Spasticity",
    "load_myoarm",
    "require_mujoco",
    "MYO_INSTALL_HINT",
    "muscles_of",
    "arm_bodies",
    "reference_body_mass",
]

MYO_INSTALL_HINT = "the musculoskeletal patient needs MyoSuite (MuJoCo): pip install exo-ilc[myo]"

#: Coordinates the exoskeleton couples to, in the order of ``ShoulderMapping``'s m.
SHOULDER_JOINTS = (
    "elv_angle_r",
    "shoulder_elv_r",
    "shoulder1_r2_r",
    "shoulder_rot_r",
    "elbow_flexion_r",
)
#: Hinges kept (the rest are locked): the coupled ones and the shoulder girdle's.
_GIRDLE = ("sternoclavicular", "unrotscap", "acromioclavicular", "unrothum")

#: Winter's segment mass fractions of the upper arm and the forearm with the hand.
_WINTER_ARM_FRACTION = 0.028 + 0.022


def require_mujoco():
    """Import MuJoCo and myo_sim, or raise the one-line install hint.

    Returns
    -------
    (module, module)
        ``mujoco`` and ``myo_sim``.

    Raises
    ------
    ExoIlcInputError
        When MyoSuite (or MuJoCo) is not installed.
    """
    try:
        import mujoco
        import myo_sim
    except ImportError as exc:
        raise ExoIlcInputError(MYO_INSTALL_HINT) from exc
    return mujoco, myo_sim


def _number(key: str, value, low: float, high: float = math.inf) -> float:
    """A float in [low, high], or the one-line error naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ExoIlcInputError(f"{key}: must be a number, got {value!r}")
    value = float(value)
    if not (low <= value <= high):  # also NaN
        bound = f"in [{low:g}, {high:g}]" if math.isfinite(high) else f">= {low:g}"
        raise ExoIlcInputError(f"{key}: must be {bound}, got {value!r}")
    return value


def _groups(key: str, names) -> tuple[str, ...]:
    """Group or muscle names, checked."""
    if isinstance(names, str):
        names = (names,)
    known = set(MUSCLE_GROUPS) | {m for g in MUSCLE_GROUPS.values() for m in g}
    out = tuple(names)
    for name in out:
        if name not in known:
            raise ExoIlcInputError(
                f"{key}: unknown muscle group {name!r} (groups: {', '.join(MUSCLE_GROUPS)}, "
                "or a muscle's name)"
            )
    return out


def muscles_of(names) -> tuple[str, ...]:
    """The muscles of groups or muscle names, in the given order, each once.

    Parameters
    ----------
    names : iterable of str
        Keys of :data:`MUSCLE_GROUPS` or muscle names.

    Returns
    -------
    tuple of str
    """
    out: list[str] = []
    for name in names:
        for muscle in MUSCLE_GROUPS.get(name, (name,)):
            if muscle not in out:
                out.append(muscle)
    return tuple(out)


@dataclass(frozen=True)
class Spasticity:
    """A velocity-dependent stretch reflex (Lance 1980), per muscle.

    ``a_reflex(t) = gain * max(0, v(t - delay) - threshold)``, with v the muscle's
    lengthening speed in optimal fibre lengths per second (MuJoCo's L0), added to the tone
    and clipped to [0, 1] as the muscle's excitation.

    Attributes
    ----------
    gain : float
        Activation per L0/s above the threshold (>= 0).
    threshold : float
        L0/s (>= 0).
    delay_ms : float
        Reflex delay (ms, >= 0), rounded to whole samples of the trial.
    groups : tuple of str
        Muscle groups (or muscles) with the reflex.
    """

    gain: float = 1.0
    threshold: float = 0.1
    delay_ms: float = 30.0
    groups: tuple = ("elbow_flexors", "elbow_extensors")

    @classmethod
    def from_value(cls, value) -> Spasticity | None:
        """A Spasticity from itself, a dict of its fields, or None.

        Parameters
        ----------
        value : Spasticity, dict or None
            E.g. ``{"gain": 2.0, "delay_ms": 40}``; missing fields keep their defaults.

        Returns
        -------
        Spasticity or None
        """
        if value is None or isinstance(value, Spasticity):
            return value
        if not isinstance(value, dict):
            raise ExoIlcInputError(f"spasticity: must be a table of gain, threshold, "
                                   f"delay_ms, groups; got {value!r}")  # fmt: skip
        unknown = set(value) - {"gain", "threshold", "delay_ms", "groups"}
        if unknown:
            raise ExoIlcInputError(f"spasticity.{sorted(unknown)[0]}: unknown key")
        base = cls()
        return cls(
            gain=_number("spasticity.gain", value.get("gain", base.gain), 0.0),
            threshold=_number("spasticity.threshold", value.get("threshold", base.threshold), 0),
            delay_ms=_number("spasticity.delay_ms", value.get("delay_ms", base.delay_ms), 0.0),
            groups=_groups("spasticity.groups", value.get("groups", base.groups)),
        )


@dataclass(frozen=True)
class MyoOptions:
    """The patient's options, validated (a bad value raises one line naming its key).

    Attributes
    ----------
    passive_scale : float
        Passive muscle force relative to the shipped model's (1.0 = as shipped, 0 = none).
    tone : dict
        Constant activation in [0, 1] per muscle group (or muscle), e.g.
        ``{"elbow_flexors": 0.05}``; ``{"all": a}`` sets every group.
    spasticity : Spasticity or None
        The stretch reflex; None = none.
    body_mass : float or None
        kg: every arm segment's mass and inertia scaled by ``body_mass / reference_mass``
        (the reference: the body mass whose Winter fractions give the shipped upper arm
        plus forearm and hand, about 75.6 kg); None = as shipped.
    """

    passive_scale: float = 1.0
    tone: dict = field(default_factory=dict)
    spasticity: Spasticity | None = None
    body_mass: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "passive_scale", _number("passive_scale", self.passive_scale, 0))
        if not isinstance(self.tone, dict):
            raise ExoIlcInputError(f"tone: must be a table group = activation, got {self.tone!r}")
        tone = {}
        for group, value in self.tone.items():
            if group == "all":
                for g in MUSCLE_GROUPS:
                    tone[g] = _number("tone.all", value, 0.0, 1.0)
                continue
            _groups(f"tone.{group}", (group,))
            tone[group] = _number(f"tone.{group}", value, 0.0, 1.0)
        object.__setattr__(self, "tone", tone)
        object.__setattr__(self, "spasticity", Spasticity.from_value(self.spasticity))
        if self.body_mass is not None:
            object.__setattr__(self, "body_mass", _number("body_mass", self.body_mass, 1.0, 500))

    def describe(self) -> dict:
        """The options as plain data, for run records."""
        sp = self.spasticity
        return {
            "passive_scale": self.passive_scale,
            "tone": dict(self.tone),
            "spasticity": None if sp is None else {
                "gain": sp.gain, "threshold": sp.threshold, "delay_ms": sp.delay_ms,
                "groups": list(sp.groups),
            },
            "body_mass": self.body_mass,
        }  # fmt: skip


_BASE: dict = {}


def _base_model():
    """The compiled myoarm_r with locked joints and no contacts (built once per process)."""
    if "model" not in _BASE:
        mujoco, myo_sim = require_mujoco()
        # myo_sim attaches fragments with an empty prefix; MuJoCo warns of it (a Python
        # warning, a line on stdout and a MUJOCO_LOG.TXT in the working folder): keep quiet.
        handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                _BASE["model"] = _build(mujoco, myo_sim.load_spec("myoarm_r"))
        finally:
            mujoco.set_mju_user_warning(handler)
    return _BASE["model"]


def _build(mujoco, spec):
    """Lock the joints the exoskeleton does not move, drop contacts and idle muscles."""
    for joint in list(spec.joints):
        if joint.name not in SHOULDER_JOINTS and not joint.name.startswith(_GIRDLE):
            spec.delete(joint)
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    idle = _idle_tendons(mujoco, spec.compile())
    for actuator in list(spec.actuators):
        if actuator.target in idle:
            spec.delete(actuator)
    for tendon in list(spec.tendons):
        if tendon.name in idle:
            spec.delete(tendon)
    return spec.compile()


def _idle_tendons(mujoco, model, poses: int = 20) -> set:
    """Tendons with no moment arm on any coordinate left (they cross locked joints only).

    Their length is constant, so their muscles' forces are internal to one rigid body and
    move nothing; removing them leaves the dynamics as they are and steps about 20 % faster.
    """
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    J = np.zeros((model.ntendon, model.nv))
    arm = np.zeros(model.ntendon)
    for _ in range(poses):
        data.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_fwdPosition(model, data)
        mujoco.mju_sparse2dense(
            J, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind
        )
        arm = np.maximum(arm, np.abs(J).max(axis=1))
    return {model.tendon(i).name for i in np.flatnonzero(arm < 1e-12)}


def arm_bodies(model) -> np.ndarray:
    """Ids of the arm's bodies: the clavicle and everything it carries.

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    (k,) int array
    """
    first = model.body("clavicle_r").id
    ids = [first]
    for b in range(first + 1, model.nbody):
        if model.body_parentid[b] in ids:
            ids.append(b)
    return np.array(ids)


def reference_body_mass(model) -> float:
    """The body mass (kg) whose Winter fractions give the model's upper arm, forearm, hand.

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    float
    """
    hum = model.body("humerus_r").id
    return float(model.body_subtreemass[hum]) / _WINTER_ARM_FRACTION


def load_myoarm(options: MyoOptions):
    """A fresh compiled myoarm_r with ``options`` applied (passive scale, body mass).

    Parameters
    ----------
    options : MyoOptions

    Returns
    -------
    mujoco.MjModel
        Tone and spasticity are applied by the plant while it steps (they are controls).
    """
    mujoco, _ = require_mujoco()
    model = copy.deepcopy(_base_model())
    model.actuator_biasprm[:, 7] *= options.passive_scale  # fpmax: passive force at lmax
    model.actuator_gainprm[:, 7] *= options.passive_scale
    if options.body_mass is not None:
        factor = options.body_mass / reference_body_mass(model)
        ids = arm_bodies(model)
        model.body_mass[ids] *= factor
        model.body_inertia[ids] *= factor
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model
