"""A clinic session: recorded trials in, the next feedforward out (:class:`Session`).

The open-closed ILC of eq. (12): the exoskeleton runs eq. (9) and the PD of eq. (20) within
a trial; between trials a law of :mod:`exo_ilc.control.registry` turns the recorded trial
into the next feedforward ``u_ff``.

``next_feedforward.csv`` holds, on the reference's grid, ``u_ff1..N`` (rad/s^2, the learned
outer-loop input of eq. 12) and ``tau_ff1..N`` (N m, the torque it implies along the
reference through the session's model, :meth:`Session.tau_ff`). Safety
(:class:`SessionLimits`): a trial whose worst max |e| is over ``growth_factor`` times the best
trial's (and above ``growth_floor``) does not advance the session (the next feedforward is the
one the best trial ran); an update over the effort limits is replaced by the nearest feasible.

A law is called on the newest trial only; a law that needs the history or a model of the arm
gets it through providers (``LawContext.providers``): ``"session_trials"`` returns the trials
the law learns from (accepted and not excluded, oldest first), then the providers given to
:meth:`Session.open` / :meth:`Session.create`. A rejected trial and a trial the therapist
excludes (:meth:`Session.exclude`) never enter the identification or the law's memory: a law
that saw one is rebuilt from the others. One :class:`Session` object keeps its law between
adds (a server's warm law) as long as no other process changed the session.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from exo_ilc.control.base import PDFeedback
from exo_ilc.control.wrappers import TorqueGuard
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.session import DEFAULT_LAW
from exo_ilc.session.adding import Intake
from exo_ilc.session.create import plan_session, session_scenario, write_session
from exo_ilc.session.formats import (
    FEEDFORWARD_COLUMNS,
    REFERENCE_COLUMNS,
    Feedforward,
    read_feedforward,
    read_session_reference,
    utc_now,
)
from exo_ilc.session.ingest import SessionLimits, computed_torque, torque_violation
from exo_ilc.session.providers import default_providers
from exo_ilc.session.recorded import Recorded
from exo_ilc.session.status import AddResult, SessionStatus, TrialRow
from exo_ilc.session.store import LOCK_WAIT, SessionStore
from exo_ilc.sim.setup import scenario_law
from exo_ilc.sim.torque_map import torque_map_along

__all__ = [
    "DEFAULT_LAW",
    "SessionLimits",
    "Feedforward",
    "AddResult",
    "TrialRow",
    "SessionStatus",
    "Session",
    "FEEDFORWARD_COLUMNS",
    "REFERENCE_COLUMNS",
    "default_providers",
    "read_feedforward",
]


class Session(Recorded, Intake):
    """One patient's session in a folder: recorded trials in, the next feedforward out.

    Create one with :meth:`create`, open one with :meth:`open`. Every method takes the
    folder's lock and re-reads the records (the only state; others may add in between).

    What the session has recorded is read through the methods of
    :class:`~exo_ilc.session.recorded.Recorded` (:meth:`records`, :meth:`recorded_trial`,
    :meth:`trial_table`, :meth:`feedforward`, :meth:`movement`, :meth:`trials`,
    :meth:`status`); trials come in through those of :class:`~exo_ilc.session.adding.Intake`
    (:meth:`add`, :meth:`add_many`, :meth:`check_trial`).

    Parameters
    ----------
    root : path-like
    providers : mapping or callable, optional
        Models for laws that need them (see :class:`~exo_ilc.control.registry.LawContext`):
        a mapping of name to callable, or ``providers(session) -> mapping`` (for example a
        sim-layer builder using ``session.model``, ``session.reference`` and
        ``session.feedback``).
    wait : float
        Bounded wait for the lock (s).
    """

    def __init__(self, root, providers=None, wait: float = LOCK_WAIT):
        wait = float(wait)
        if not (math.isfinite(wait) and wait >= 0):
            raise ExoIlcInputError(f"--wait must be a finite number >= 0, got {wait!r}")
        self.store = SessionStore(root)
        self.root = self.store.root
        self.meta = self.store.read_meta()
        self.store.check_layout()
        try:
            self.limits = SessionLimits(**self.meta["limits"])
        except (TypeError, ExoIlcInputError) as exc:
            raise ExoIlcInputError(f"{self.store.meta_path}: damaged key 'limits': {exc}") from None
        self.wait = wait
        self._providers = providers
        self._reference = self._model = self._law = self._law_seen = self._scenario = None

    @classmethod
    def from_parts(cls, store, meta, limits, wait, providers, model) -> Session:
        """A session object for a folder being created (before ``session.json`` exists).

        Parameters
        ----------
        store : SessionStore
        meta : dict
            The metadata about to be written.
        limits : SessionLimits
        wait : float
        providers : mapping or callable or None
        model : ArmModel
            The session's arm.

        Returns
        -------
        Session
        """
        session = cls.__new__(cls)
        session.store, session.root, session.meta = store, store.root, meta
        session.limits, session.wait, session._providers = limits, float(wait), providers
        session._reference = session._law = session._law_seen = session._scenario = None
        session._model = model
        return session

    @classmethod
    def open(cls, root, providers=None, wait: float = LOCK_WAIT) -> Session:
        """Open an existing session folder.

        Parameters
        ----------
        root : path-like
        providers : mapping or callable, optional
        wait : float

        Returns
        -------
        Session
        """
        return cls(root, providers=providers, wait=wait)

    @classmethod
    def create(
        cls,
        root,
        reference,
        law: str | None = None,
        config=None,
        urdf=None,
        body_mass: float | None = None,
        height: float | None = None,
        sex: str | None = None,
        columns=None,
        dt: float | None = None,
        limits: SessionLimits | None = None,
        providers=None,
        wait: float = LOCK_WAIT,
    ) -> Session:
        """Create a session folder and its first ``next_feedforward.csv`` (``docs/session.md``).

        Everything is read and checked before the folder is touched
        (:func:`~exo_ilc.session.create.plan_session`).

        Parameters
        ----------
        root : path-like
            A folder that does not exist yet or is empty.
        reference : path-like
            ``t,q1,q2,q3`` CSV or OpenSim ``.mot``/``.sto`` (``exo_ilc.io.read_reference_file``).
        law : str, optional
            A law of the registry (default: the config's ``[law] type``, else DEFAULT_LAW).
        config : path-like, optional
            Scenario TOML overriding the paper's.
        urdf : path-like, optional
            The patient's arm; copied into the session with its meshes.
        body_mass, height, sex : optional
            Instead of ``urdf``: the anthropometric arm.
        columns : sequence of three str, optional
            OpenSim columns for q1, q2, q3 (``-name`` flips a sign).
        dt : float, optional
            Resample the reference to this sample time (cubic spline).
        limits : SessionLimits, optional
        providers : mapping or callable, optional
        wait : float

        Returns
        -------
        Session
        """
        import shutil

        root = Path(root)
        plan = plan_session(
            root, reference, law, config, urdf, body_mass, height, sex, columns, dt, limits
        )
        created = not root.exists()
        root.mkdir(parents=True, exist_ok=True)
        store = SessionStore(root)
        store.lock_path.touch(exist_ok=True)
        try:
            return write_session(cls, store, wait, plan, providers)
        except BaseException:
            if created and not store.meta_path.exists():
                shutil.rmtree(root, ignore_errors=True)  # our own half-made folder
            raise

    @property
    def scenario(self):
        """The scenario the session's gains come from (the paper's, overridden by the config)."""
        if self._scenario is None:
            cfg = self.meta.get("config")
            if cfg:
                self.store.read_checked(cfg, self.meta.get("hashes", {}).get(cfg))
            urdf = self.store.path(self.meta["arm"]["urdf"])
            config = self.store.path(cfg) if cfg else None
            self._scenario = session_scenario(config, urdf, self.model.joint_names)
        return self._scenario

    @property
    def joints(self) -> tuple[str, ...]:
        """The names of the session's joints, in order (its files' columns)."""
        return tuple(self.meta["arm"].get("joints") or self.model.joint_names)

    @property
    def reference(self) -> Reference:
        """The session's reference (``DIR/reference.csv``)."""
        if self._reference is None:
            name = "reference.csv"
            raw = self.store.read_checked(name, self.meta.get("hashes", {}).get(name))
            self._reference = read_session_reference(self.store.reference_path, raw, self.joints)
        return self._reference

    @property
    def model(self):
        """The session's model of the arm (:class:`~exo_ilc.dynamics.rigid_body.ArmModel`)."""
        if self._model is None:
            from exo_ilc.dynamics.rigid_body import ArmModel

            arm = self.meta["arm"]
            self.store.read_checked(arm["urdf"], arm.get("sha256"))
            # The copy made and checked when the session was created, its sha256 verified:
            # built by Pinocchio alone (no yourdfpy, no meshes: playback loads its own).
            checked = bool(arm.get("sha256"))
            path = self.store.path(arm["urdf"])
            self._model = ArmModel.load(path, geometry=False, checked=checked)
        return self._model

    @property
    def feedback(self) -> PDFeedback:
        """The PD gains of eq. (20) the exoskeleton's controller runs."""
        return self.scenario.feedback()

    @property
    def effort_limit(self) -> np.ndarray:
        """Torque limits tau_ff is checked against (N m)."""
        return np.asarray(self.meta["effort_limit"], float)

    @property
    def law_name(self) -> str:
        """The session's law."""
        return self.meta["law"]

    def providers(self) -> dict:
        """The providers handed to the law.

        ``session_trials`` (the trials the law learns from, :meth:`trials`), then
        :func:`default_providers` of this session, then the ones given to :meth:`open` /
        :meth:`create` (which win on a name clash).
        """
        out: dict[str, Callable] = {"session_trials": self.trials, "law_memory": self._memory}
        out["last_prediction"] = lambda: getattr(self, "_expected_now", None)
        out.update(default_providers(self))
        given = self._providers
        if callable(given) and not isinstance(given, Mapping):
            given = given(self)
        out.update(dict(given or {}))
        return out

    def _memory(self) -> list[dict]:
        """What the law's updates of the learned-from trials reported (``law_info``), in order."""
        return [r.get("law_info") or {} for r in self.learnable()]

    @property
    def law(self):
        """The session's learning law (built once per :class:`Session` object).

        Built like every run's (:func:`exo_ilc.sim.setup.scenario_law`), then guarded: an
        update is replaced by the nearest feedforward whose torque along the reference keeps
        the effort limits (:class:`~exo_ilc.control.wrappers.TorqueGuard`): no dead ends.
        """
        if self._law is None:
            ref = self.reference
            law, fb = scenario_law(
                self.scenario,
                self.law_name,
                self.meta.get("law_params") or {},
                self.providers(),
                reference=ref,
            )
            mine = self.feedback
            if not (np.array_equal(fb.kp, mine.kp) and np.array_equal(fb.kv, mine.kv)):
                raise ExoIlcInputError(
                    f"law {self.law_name!r} runs with other feedback gains than the scenario's; "
                    "a session needs the exoskeleton's own PD gains"
                )
            limits = torque_map_along(self.model, ref.q, ref.qd, self.effort_limit)
            change = self.scenario.config["law"]["max_torque_change"] or None  # [law] N m
            self._law = TorqueGuard(law, limits, change)
        return self._law

    def _tolerance(self) -> float:
        tol = self.meta.get("tolerance")
        return float(tol) if tol is not None else self.scenario.tolerance

    def tau_ff(self, u_ff) -> np.ndarray:
        """``A^(q_d) u_ff + n^(q_d, qd_d)`` (N m): eq. 9 on the reference, one RNEA a sample.

        Parameters
        ----------
        u_ff : (N, 3) array
            rad/s^2.
        """
        ref = self.reference
        return computed_torque(self.model, ref.q, ref.qd, u_ff)

    def torque_violation(self, tau: np.ndarray) -> str | None:
        """Why a feedforward's torque is unsafe (over the effort limits, not finite), or None.

        Parameters
        ----------
        tau : (N, 3) array
            N m.
        """
        return torque_violation(tau, self.effort_limit)

    def exclude(self, trial: int, reason: str) -> dict:
        """Exclude a trial from the learning: the therapist's decision, recorded append-only.

        The trial's record stays; it never again enters the identification, the law's memory
        or the best trial. When it is the last trial (or those after it are all excluded),
        the next trial runs the feedforward it ran, as if it had not happened.

        Parameters
        ----------
        trial : int
            Trial number (1-based).
        reason : str
            Why (one line, kept with the time).

        Returns
        -------
        dict
            The exclusion's record (the earlier one if it was excluded before; no trial or no
            reason: :class:`ExoIlcInputError`).
        """
        with self.store.lock(self.wait):
            out = self.store.exclude(self.meta, self._state(), trial, reason, utc_now())
        self._law = None
        return out
