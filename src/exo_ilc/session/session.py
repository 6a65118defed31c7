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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.control.base import PDFeedback, TrialData
from exo_ilc.control.wrappers import TorqueGuard
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import read_text_table, table_text
from exo_ilc.reference import Reference
from exo_ilc.session import DEFAULT_LAW, safety
from exo_ilc.session.create import plan_session, session_scenario, write_session
from exo_ilc.session.formats import (
    FEEDFORWARD_COLUMNS,
    REFERENCE_COLUMNS,
    Feedforward,
    read_feedforward,
    read_session_reference,
    sha256_hex,
    utc_now,
)
from exo_ilc.session.ingest import (
    SessionLimits,
    check_positions,
    check_trial_values,
    computed_torque,
    growth_verdict,
    on_grid,
    torque_violation,
    trial_data,
    trial_summary,
)
from exo_ilc.session.parsed import read_trial_csv
from exo_ilc.session.providers import default_providers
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


@dataclass(frozen=True)
class _Incoming:
    """A trial file read and checked, not yet in the session."""

    path: Path
    raw: bytes
    sha: str
    table: object


class Session:
    """One patient's session in a folder: recorded trials in, the next feedforward out.

    Create one with :meth:`create`, open one with :meth:`open`. Every method takes the
    folder's lock and re-reads the records (the only state; others may add in between).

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
            self._scenario = session_scenario(self.store.path(cfg) if cfg else None, urdf)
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
            self._model = ArmModel.load(self.store.path(arm["urdf"]))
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
        excluded = {x["trial"] for x in self.store.exclusions()}
        kept = [r for r in self.store.records() if r["accepted"] and r["trial"] not in excluded]
        return [r.get("law_info") or {} for r in kept]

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

    def _state(self):
        records = self.store.records()
        self.store.recover(self.meta, records)
        return records

    def _read_feedforward(self, name: str, records: list[dict]) -> Feedforward:
        sha = self.store.known_hashes(self.meta, records).get(name)
        return read_feedforward(
            self.store.path(name), self.store.read_checked(name, sha), self.joints
        )

    def records(self) -> list[dict]:
        """Every trial record (under the lock, after recovery)."""
        with self.store.lock(self.wait):
            return self._state()

    def trials(self) -> list[TrialData]:
        """The trials the law learns from as it sees them: accepted, not excluded, oldest first.

        Each is checked by its sha256. A rejected trial (growth, a refused update) and a
        trial the therapist excluded are left out.
        """
        records = self.store.records()
        excluded = {x["trial"] for x in self.store.exclusions()}
        return [
            self._trial_data(
                self._load_trial(r), self._read_feedforward(r["ran_feedforward"], records)
            )
            for r in records
            if r["accepted"] and r["trial"] not in excluded
        ]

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

    def _load_trial(self, record):
        name = f"trials/{record['sha256']}.csv"
        raw = self.store.read_checked(name, record["sha256"])
        path = self.store.path(name)
        return read_trial_csv(path, text=table_text(path, raw), joints=self.joints)

    def next_feedforward(self) -> Feedforward:
        """The feedforward the next trial must run (``DIR/next_feedforward.csv``)."""
        with self.store.lock(self.wait):
            records = self._state()
            return self._read_feedforward(
                self.store.current_feedforward(self.meta, records), records
            )

    def status(self) -> SessionStatus:
        """The session's trials, one row each, and what runs next.

        Returns
        -------
        SessionStatus
            (A read-only, archived folder is read under a shared lock or none, unchanged.)
        """
        writable = self.store.writable()
        with self.store.lock(self.wait, shared=not writable):
            records = self._state() if writable else self.store.records()
        return SessionStatus.from_records(
            self.root, self.law_name, self.meta, records, self._tolerance(), self.store.exclusions()
        )

    def _trial_data(self, table, ran: Feedforward, how: list | None = None) -> TrialData:
        """A trial table on the reference grid as TrialData (u_ff = what it ran)."""
        return trial_data(
            table, self.reference, ran.u_ff, self.feedback, self.model, self.limits, how
        )

    def add(self, trial_path) -> AddResult:
        """Ingest a recorded trial and write the next feedforward (the same file twice: no-op).

        Parameters
        ----------
        trial_path : path-like
            Trial CSV: ``t,q1,q2,q3`` and optionally ``qd*, qdd*, tau*, u*``.

        Returns
        -------
        AddResult
            (A bad file: one-line :class:`ExoIlcInputError`, the session unchanged.)
        """
        return self.add_many([trial_path])[0]

    def check_trial(self, trial_path) -> None:
        """Validate a trial file as :meth:`add` would (one-line :class:`ExoIlcInputError`).

        Parameters
        ----------
        trial_path : path-like
            Trial CSV.
        """
        self._incoming(Path(trial_path))

    def _incoming(self, path: Path) -> _Incoming:
        if self.store.holds(path):
            raise ExoIlcInputError(
                f"{path}: a file of the session folder itself, not a recorded trial"
            )
        text = read_text_table(path, self.limits.max_file_bytes)
        raw = text.encode()
        table = read_trial_csv(path, text=text, joints=self.joints)
        ref = self.reference
        check_positions(table, self.model, self.limits, ref)
        check_trial_values(table, self.limits, self.effort_limit)
        on_grid(table, ref, self.limits)
        return _Incoming(path, raw, sha256_hex(raw), table)

    def add_many(self, trial_paths) -> list[AddResult]:
        """Add several trial files: all are validated first, then added in order.

        Parameters
        ----------
        trial_paths : sequence of path-like
            Trial CSVs, in the order they were recorded.

        Returns
        -------
        list of AddResult
            One per file, in order.

        Raises
        ------
        ExoIlcInputError
            A file is refused: nothing was added, not even the files before it (the message
            names the file and says so).
        """
        paths = [Path(p) for p in trial_paths]
        incoming = []
        for path in paths:
            try:
                incoming.append(self._incoming(path))
            except ExoIlcInputError as exc:
                if len(paths) == 1:
                    raise
                raise ExoIlcInputError(
                    f"{exc}; nothing was added (the {len(paths)} files are checked before any "
                    "is added)"
                ) from None
        results = []
        with self.store.lock(self.wait):
            records = self._state()
            for item in incoming:
                result = self._add_locked(item, records)
                if not result.duplicate:
                    records.append(result.record)
                results.append(result)
        return results

    def _add_locked(self, item: _Incoming, records: list[dict]) -> AddResult:
        """Add one checked trial (the lock held, ``records`` current)."""
        path, table = item.path, item.table
        seen = [r for r in records if r["sha256"] == item.sha]  # kept out, then the same again:
        repeat = bool(seen) and seen[-1] is records[-1] and safety.kept_out(seen[-1])
        if seen and not repeat:
            r = seen[0]
            return AddResult(r["trial"], r["accepted"], r["reason"], True, r, path.name)
        exclusions = self.store.exclusions()
        if self._law_seen != (len(records), len(exclusions)):
            self._law = None  # another process changed the session: rebuild from the records
        excluded = {x["trial"] for x in exclusions}
        kept = [r for r in records if r["trial"] not in excluded]
        ran_name = self.store.current_feedforward(self.meta, records, exclusions)
        ran = self._read_feedforward(ran_name, records)
        how = []
        data = self._trial_data(table, ran, how)
        k = len(records) + 1
        max_e = np.abs(data.e).max(axis=0)
        reason, departure = safety.judge(self.store, ran_name, records, data, repeat)
        self._expected_now = safety.stored_prediction(self.store, ran_name, records)
        reason = reason or growth_verdict(kept, float(max_e.max()), self.limits)
        new_ff = expected = None
        law_info: dict = {}
        if reason is None:
            new_ff, expected, reason, law_info = safety.update_bytes(self, data)
            if new_ff is None:
                self._law = None  # it saw a trial it must not keep
        if new_ff is not None:
            next_name, note = self.store.feedforward_name(k), law_info.pop("note", None)
            next_source = f"the {self.law_name} update of trial {k}" + (f" ({note})" * bool(note))
        elif safety.kept_out({"reason": reason}):  # the next trial runs the same proposal again
            next_name, next_source = ran_name, f"trial {k} kept out: the same feedforward"
        else:
            this = {"trial": k, "max_abs_error": max_e.tolist(), "ran_feedforward": ran_name}
            b = min([*kept, this], key=lambda r: max(r["max_abs_error"]))
            next_name = b["ran_feedforward"]
            next_source = f"fallback: the feedforward best trial {b['trial']} ran"
        pred = None if expected is None else safety.prediction_bytes(self.reference.t, expected)
        hashes = self.store.known_hashes(self.meta, records)
        record = {
            "trial": k,
            "file": path.name,
            "sha256": item.sha,
            "bytes": len(item.raw),
            "added": utc_now(),
            **trial_summary(table, data, how),
            "ran_feedforward": ran_name,
            "accepted": reason is None,
            "reason": reason,
            "next_feedforward": next_name,
            "next_sha256": sha256_hex(new_ff) if new_ff is not None else hashes.get(next_name),
            "next_source": next_source,
            "departure": None if math.isnan(departure) else departure,
            "next_prediction_sha256": None if pred is None else sha256_hex(pred),
            "law_info": law_info if new_ff is not None else None,
        }
        # Writes: content first (named by nothing yet), then the record (commit point),
        # then what is derived from the records.
        files = {} if new_ff is None else {next_name: new_ff}
        if pred is not None:
            files[safety.prediction_name(next_name)] = pred
        self.store.commit_trial(item.sha, item.raw, files, k, record)
        self.store.recover(self.meta, [*records, record])
        self._law_seen = (k, len(exclusions))
        return AddResult(k, reason is None, reason, False, record, path.name)
