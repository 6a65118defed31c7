"""Scenarios as data: the paper's values in a TOML file shipped with the package.

:func:`load_scenario` reads the shipped ``scenarios/paper.toml``, overrides it key by key with
a user's file, and validates every key (unknown keys, wrong types and out-of-range values are
errors that name the file and the key). :class:`Scenario` builds the objects of a run from it:
reference, feedback, law, disturbance, plants.

The number of joints and their names come from the arm (``[arm] joints``, 3 or 7, or the
joints of ``[arm] urdf``): :attr:`Scenario.n_joints`, :attr:`Scenario.joint_names`. How
per-joint keys are written, and what the paper's three-joint values give other arms:
:mod:`exo_ilc.config.joints`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from exo_ilc.checks import (
    merge,
    validate,
)
from exo_ilc.config.joints import (
    PAPER_JOINTS,
    adapt_defaults,
    arm_joint_names,
    disturbance_terms,
    resolve_joints,
    tables_over_lists,
)
from exo_ilc.config.schema import PAPER_LAW_OPTIONS as _OPTIONS
from exo_ilc.config.schema import PLANTS, SCHEMA
from exo_ilc.config.sections import ScenarioSections, scenario_sections
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.sgn_pdd2 import SgnPDD2
from exo_ilc.disturbance import Disturbance
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference

__all__ = [
    "load_scenario",
    "load_run_scenario",
    "Scenario",
    "PAPER_SCENARIO",
    "N_JOINTS",
    "MAX_SAMPLES",
    "PLANTS",
    "SCHEMA",
]

#: The paper's arm's number of joints (a scenario's own is :attr:`Scenario.n_joints`).
N_JOINTS = PAPER_JOINTS
PAPER_SCENARIO = "paper.toml"
#: Most samples per trial (run.duration / run.dt + 1): 10^6 samples are 8 MB per signal and
#: joint, and a run keeps about a dozen signals per kept iteration.
MAX_SAMPLES = 1_000_000


def _resolve(base_dir: Path | None, name: str) -> Path:
    p = Path(name)
    return p if p.is_absolute() or base_dir is None else base_dir / p


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ExoIlcInputError(f"scenario file not found: {str(path)!r}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ExoIlcInputError(f"{path}: not valid TOML: {exc}") from None


def load_scenario(
    path: str | Path | None = None, arm: dict | None = None, unset: dict | None = None
) -> Scenario:
    """The paper's scenario, overridden key by key by the file at ``path`` if given.

    Parameters
    ----------
    path : path-like, optional
        A TOML file with any subset of the keys of the shipped ``paper.toml``.
    arm : dict, optional
        Keys of ``[arm]`` set on top of the file's (a command line's ``--urdf`` or
        ``--joints``, named so in an error when no file is given), before the per-joint
        defaults are chosen for the arm; a relative ``urdf`` is resolved from the file's
        folder (give a command line's absolute).
    unset : dict, optional
        ``{(table, key): value or value(n_joints)}`` for per-joint keys that the paper gives
        for its own arm only (``("reference", "q_final")``), used on an arm of another number
        of joints when the file does not give them: a session reads its motion from its
        reference file.

    Returns
    -------
    Scenario

    Raises
    ------
    ExoIlcInputError
        Naming the file and the key: unknown keys, wrong types, values out of range, values
        that do not fit the arm's joints.
    """
    shipped = resources.files("exo_ilc") / "scenarios" / PAPER_SCENARIO
    with shipped.open("rb") as fh:
        base = tomllib.load(fh)
    base = validate(base, SCHEMA, (), PAPER_SCENARIO)
    if path is None and not arm:
        return Scenario(base)
    source = " ".join(f"--{key}" for key in arm) if path is None else str(path)
    base_dir = None if path is None else Path(path).parent
    user = {} if path is None else validate(_read_toml(Path(path)), SCHEMA, (), source)
    given = dict(user.get("arm", {}))
    if arm:
        given.update(validate({"arm": arm}, SCHEMA, (), source)["arm"])
        if "urdf" in arm and "joints" not in arm:
            given.pop("joints", None)  # the URDF named last gives the joints
        user = {**user, "arm": given}
    merged_arm = merge(base["arm"], given)
    if given.get("joints") is not None and merged_arm["urdf"]:
        raise ExoIlcInputError(
            f"{source}: arm.joints: read for the anthropometric arm only; with arm.urdf set "
            "the URDF's joints are used (remove the key)"
        )
    try:
        names = arm_joint_names(merged_arm, lambda name: _resolve(base_dir, name))
        defaults = tables_over_lists(adapt_defaults(base, len(names)), user, names)
        for (table, key), value in (unset or {}).items():
            if defaults[table][key] is None:
                defaults[table][key] = value(len(names)) if callable(value) else value
    except ExoIlcInputError as exc:
        raise ExoIlcInputError(f"{source}: {exc}") from None
    config = merge(defaults, user)
    _check_used(user, config, source)
    if "musculoskeletal" in config["run"]["plants"] and len(names) != 3:
        raise ExoIlcInputError(
            f"{source}: run.plants: 'musculoskeletal' is MyoSuite's arm, whose joints are the "
            f"paper's 3; this scenario's arm has {len(names)} (remove the plant, or use the "
            "3-joint arm)"
        )
    return Scenario(config, source, base_dir)


#: The keys of ``[law]`` that only the paper's law reads: an alias of its ``[law.params]``
#: (its options and schedules; the same values, the same run).
PAPER_LAW_KEYS = (*_OPTIONS, "sign_deadband", "M", "M1", "M2")
PAPER_LAWS = ("sgn_pdd2", "sgn_pdd2_open_loop")


def _check_used(user: dict, config: dict, source: str) -> None:
    """Refuse keys of a user's file that the run it describes would ignore."""
    law = user.get("law", {})
    if config["law"]["type"] not in PAPER_LAWS:
        for key in PAPER_LAW_KEYS:
            if key in law:
                raise ExoIlcInputError(
                    f"{source}: law.{key}: read by the paper's law only, and law.type is "
                    f"{config['law']['type']!r} (remove the key, or set type = 'sgn_pdd2')"
                )
    keep = user.get("run", {}).get("keep_iterations", [])
    iterations = config["run"]["iterations"]
    for k in keep:
        if k > iterations:
            raise ExoIlcInputError(
                f"{source}: run.keep_iterations: {k} is beyond run.iterations = {iterations}"
            )


def load_run_scenario(
    path: str | Path | None = None,
    iterations: int | None = None,
    engine: str | None = None,
    arm: dict | None = None,
) -> Scenario:
    """:func:`load_scenario` with the command-line overrides, every input checked.

    Parameters
    ----------
    path : path-like, optional
        A TOML file overriding the paper's scenario.
    iterations : int, optional
        ``--iterations``: overrides ``run.iterations`` (validated like the TOML key).
    engine : {"compiled", "pinocchio"}, optional
        ``--engine``: overrides ``nonlinear.engine``.
    arm : dict, optional
        ``--urdf`` / ``--joints``: keys of ``[arm]`` (see :func:`load_scenario`).

    Returns
    -------
    Scenario
        With its reference built once, so that a bad reference is refused before anything
        is written.
    """
    scenario = load_scenario(path, arm)
    if iterations is not None:
        scenario = scenario.overridden({"run": {"iterations": iterations}}, "--iterations")
    if engine is not None:
        scenario = scenario.overridden({"nonlinear": {"engine": engine}}, "--engine")
    scenario.reference()  # every input is checked before anything is written
    return scenario


@dataclass
class Scenario:
    """A validated scenario and the objects it describes.

    Attributes
    ----------
    config : dict
        The full configuration (the paper's values overridden by the user's).
    source : str
        Where it came from.
    base_dir : Path or None
        Folder relative file names (reference file, URDF) are resolved from.
    """

    config: dict
    source: str = PAPER_SCENARIO
    base_dir: Path | None = None

    def __post_init__(self):
        run = self.config["run"]
        steps = run["duration"] / run["dt"]
        if steps + 1 > MAX_SAMPLES:
            raise ExoIlcInputError(
                f"{self.source}: run.duration / run.dt = {run['duration']} / {run['dt']} gives "
                f"{steps + 1:.4g} samples per trial, more than {MAX_SAMPLES:,} (raise run.dt "
                "or shorten run.duration)"
            )
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise ExoIlcInputError(
                f"{self.source}: run.duration = {run['duration']} is not a whole number of "
                f"run.dt = {run['dt']}"
            )
        arm = self.config["arm"]
        if arm["table"] == "de_leva" and arm["sex"] == "":
            raise ExoIlcInputError(f"{self.source}: arm.sex: de Leva's table needs male/female")
        try:
            self._joint_names = arm_joint_names(arm, self.resolve)
        except ExoIlcInputError as exc:
            raise ExoIlcInputError(f"{self.source}: {exc}") from None
        params = self.arm_parameters()
        segments = None if params is None else tuple(seg.name for seg in params.segments)
        self.config = resolve_joints(self.config, self._joint_names, segments, self.source)
        self._check_law(self.config["law"])
        if self.config["reference"]["type"] == "file" and not self.config["reference"]["file"]:
            raise ExoIlcInputError(f"{self.source}: reference.file: needed by type = 'file'")

    def _check_law(self, law: dict) -> None:
        """The law's parameters, read from ``[law.params]`` and (the paper's) ``[law]`` keys."""
        from exo_ilc.control.registry import check_params

        alias = self.law_alias  # the paper's law's, whatever law.type (the option study's)
        both = sorted(set(alias) & set(law["params"])) if law["type"] in PAPER_LAWS else []
        if both:
            raise ExoIlcInputError(
                f"{self.source}: law.params.{both[0]}: also given as law.{both[0]} (give one)"
            )
        check_params(PAPER_LAWS[0], alias, self.n_joints, f"{self.source}: law")
        check_params(law["type"], law["params"], self.n_joints, f"{self.source}: law.params")

    def overridden(self, override: dict, source: str) -> Scenario:
        """A new scenario with ``override`` validated like a scenario file and applied.

        Command-line options go through here, so that they obey the same ranges as the TOML
        keys they stand for (``--iterations`` is ``run.iterations``, in [1, 100000]).

        Parameters
        ----------
        override : dict
            Nested keys, e.g. ``{"run": {"iterations": 10}}``.
        source : str
            What to name in an error, e.g. ``"--iterations"``.

        Returns
        -------
        Scenario

        Examples
        --------
        >>> load_scenario().overridden({"run": {"iterations": 7}}, "--iterations").iterations
        7
        >>> load_scenario().overridden({"run": {"iterations": 0}}, "--iterations")
        Traceback (most recent call last):
        ...
        exo_ilc.errors.ExoIlcInputError: --iterations: run.iterations: 0 is outside [1, 100000]
        """
        checked = validate(override, SCHEMA, (), source)
        return Scenario(self._merged(checked, source), self.source, self.base_dir)

    def with_config(self, override: dict, source: str | None = None) -> Scenario:
        """A new scenario with ``override`` (keys already checked) applied.

        For overrides the program writes itself (a robustness scenario, a cohort patient):
        the result is validated as a whole like every scenario.

        Parameters
        ----------
        override : dict
            Nested keys.
        source : str, optional
            The new scenario's source (default this one's).

        Returns
        -------
        Scenario
        """
        source = source or self.source
        return Scenario(self._merged(override, source), source, self.base_dir)

    def _merged(self, override: dict, source: str) -> dict:
        """The configuration with ``override`` applied (tables by joint name too)."""
        if "joints" in override.get("arm", {}) or "urdf" in override.get("arm", {}):
            return merge(self.config, override)  # another arm: the lists are not its joints
        try:
            base = tables_over_lists(self.config, override, self.joint_names)
        except ExoIlcInputError as exc:
            raise ExoIlcInputError(f"{source}: {exc}") from None
        return merge(base, override)

    # ------------------------------------------------------------------ builders
    def resolve(self, name: str) -> Path:
        """A file named in the scenario, relative to the scenario file's folder.

        Parameters
        ----------
        name : str
            As written in the scenario (absolute, or relative to its file).

        Returns
        -------
        Path
        """
        return _resolve(self.base_dir, name)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The arm's joints, in the order of q (from the URDF, or the anthropometric arm's)."""
        return self._joint_names

    @property
    def n_joints(self) -> int:
        """The arm's number of joints (``[arm] joints``, or the URDF's)."""
        return len(self._joint_names)

    @property
    def sections(self) -> ScenarioSections:
        """The sections other layers read (run, plant, variations, law, patient model), typed.

        Built from :attr:`config` (:func:`~exo_ilc.config.sections.scenario_sections`).
        """
        return scenario_sections(self.config, self.law_params)

    @property
    def iterations(self) -> int:
        """K."""
        return int(self.config["run"]["iterations"])

    @property
    def tolerance(self) -> float:
        """Tracking tolerance (rad)."""
        return float(self.config["run"]["tolerance"])

    def reference(self) -> Reference:
        """q_d on the scenario's grid.

        ``type = "file"`` reads ``reference.file`` like every command
        (:meth:`Reference.from_file`: a header of ``t`` and ``q1..qN`` or ``q_<joint>``, or none;
        ``.mot``/``.sto``) with the arm's joints, resampled to ``run.dt``.
        """
        cfg, run = self.config["reference"], self.config["run"]
        if cfg["type"] == "quintic":
            ref = Reference.quintic(cfg["q_final"], run["duration"], run["dt"], cfg["q_initial"])
            return self._within_safety(ref, "reference")
        path = self.resolve(cfg["file"])
        where = f"reference.file {str(path)!r}"
        try:
            ref = Reference.from_file(
                path, dt=run["dt"], dt_option="run.dt", joints=self.joint_names
            )
        except ExoIlcInputError as exc:
            message = str(exc)
            if message.startswith(f"{path}: "):
                message = message[len(str(path)) + 2 :]
            raise ExoIlcInputError(f"{where}: {message}") from None
        return self._within_safety(ref, where)

    def _within_safety(self, ref: Reference, where: str) -> Reference:
        """Refuse a reference that leaves the ``[safety]`` bounds (no trial could complete)."""
        safety = self.config["safety"]
        for name, signal, bound in (
            ("q", ref.q, safety["max_abs_q"]),
            ("qd", ref.qd, safety["max_abs_qd"]),
        ):
            peak = float(np.abs(signal).max())
            if peak > bound:
                i, j = np.unravel_index(int(np.abs(signal).argmax()), signal.shape)
                raise ExoIlcInputError(
                    f"{where}: |{name}{j + 1}| reaches {peak:.4g} at t = {ref.t[i]:g} s, beyond "
                    f"safety.max_abs_{name} = {bound:g}: no trial could complete"
                )
        return ref

    def feedback(self) -> PDFeedback:
        """Kp, Kv of eq. (20)."""
        return PDFeedback(self.config["feedback"]["kp"], self.config["feedback"]["kv"])

    @property
    def law_name(self) -> str:
        """The scenario's law (``[law] type``), a name of the law registry."""
        return self.config["law"]["type"]

    @property
    def law_params(self) -> dict:
        """The gains of the scenario's law (:meth:`params_for` of :attr:`law_name`)."""
        return self.params_for(self.law_name)

    @property
    def law_alias(self) -> dict:
        """The paper's law's parameters written as ``[law]`` keys (``hole``, ``[law.M]``, ...).

        An alias of its ``[law.params]``, kept so that scenario files written so run the same;
        empty when the file sets none.
        """
        law = self.config["law"]
        return {key: law[key] for key in PAPER_LAW_KEYS if key in law}

    def params_for(self, name: str, params: dict | None = None) -> dict:
        """The parameters the scenario gives law ``name`` (unchecked: the registry checks them).

        Parameters
        ----------
        name : str
            A registered law.
        params : dict, optional
            Parameters that replace the scenario's ``[law.params]`` (a session's stored ones,
            a study's).

        Returns
        -------
        dict
            ``[law.params]`` when ``name`` is the scenario's law (or ``params``), on top of the
            paper's ``[law]`` keys (:attr:`law_alias`) when ``name`` is one of the paper's laws.
        """
        own = dict(self.config["law"]["params"]) if name == self.law_name else {}
        alias = self.law_alias if name in PAPER_LAWS else {}
        return {**alias, **(own if params is None else dict(params))}

    @property
    def seed(self) -> int:
        """Seed of everything random in the scenario (``[run] seed``)."""
        return int(self.config["run"]["seed"])

    def paper_law(self) -> SgnPDD2:
        """The paper's law with the scenario's options and schedules, built by the registry.

        Whatever ``[law] type`` names (:func:`exo_ilc.sim.setup.scenario_law` builds the
        scenario's own law): ``sgn_pdd2`` with :meth:`params_for` it.
        """
        from exo_ilc.control.registry import LawContext, make_law

        run = self.config["run"]
        samples = round(run["duration"] / run["dt"]) + 1
        context = LawContext(self.feedback(), run["dt"], samples)
        return make_law("sgn_pdd2", context, self.params_for("sgn_pdd2"))[0]

    def disturbance(self) -> Disturbance:
        """eta(t): the paper's eq. (19) on its arm; on other arms none unless the file has one.

        ``[disturbance]`` keys are ``joint1 .. jointN`` or joint names.
        """
        return Disturbance(disturbance_terms(self.config["disturbance"], self.joint_names))

    def urdf_path(self) -> Path | None:
        """The arm's URDF file (``[arm] urdf``, resolved from the scenario's folder), or None."""
        urdf = self.config["arm"]["urdf"]
        return self.resolve(urdf) if urdf else None

    def arm_parameters(self):
        """The nominal arm's parameters (None when a URDF file is given).

        :class:`~exo_ilc.arm.ArmParameters` for the paper's three joints,
        :class:`~exo_ilc.arm.LimbParameters` for ``[arm] joints = 7``.
        """
        from exo_ilc.arm import arm_from_anthropometry

        cfg = self.config["arm"]
        if cfg["urdf"]:
            return None
        return arm_from_anthropometry(
            cfg["body_mass"],
            cfg["height"],
            sex=cfg["sex"] or None,
            table=cfg["table"],
            joints=cfg.get("joints", N_JOINTS),
        )
