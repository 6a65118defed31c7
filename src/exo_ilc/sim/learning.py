"""The learning loop: K trials of plant + feedback, the law updating the feedforward between.

:func:`run_learning` keeps per-iteration records (max |e_i|, RMS e_i, |se_i|, the M values,
peak |u_i|) and the full signals of chosen iterations. A trial that diverges stops the loop;
the records so far are kept and the reason is stated in :attr:`LearningRun.stopped`. With
``stop_within`` a run also stops at the first trial whose every joint is within that
tolerance (:attr:`StopReason.LEARNED`). Every completed trial is announced to
:func:`exo_ilc.parallel.progress.trial_done` (what advances a progress bar of many runs).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numba import njit
from tqdm import tqdm

from exo_ilc.control.base import LearningLaw, PDFeedback, TrialData
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged
from exo_ilc.parallel.progress import trial_done
from exo_ilc.reference import Reference
from exo_ilc.sim.plant import Plant

__all__ = ["LearningRun", "StopReason", "run_learning", "RECORD_KEYS"]


class StopReason(StrEnum):
    """Why a learning run ended before its last iteration (:attr:`LearningRun.stop`)."""

    #: A trial left the safety bound or the simulation failed (the records so far are kept).
    DIVERGED = "diverged"
    #: The law produced a non-finite feedforward.
    NON_FINITE = "non_finite"
    #: The user stopped it (Ctrl-C, SIGTERM).
    INTERRUPTED = "interrupted"
    #: It did not start: the law needs a model of the arm that the plant cannot supply.
    NOT_RUN = "not_run"
    #: Every joint was within the run's ``stop_within`` tolerance: learned, nothing left to do.
    LEARNED = "learned"


#: Per-iteration, per-joint records of a run.
RECORD_KEYS = (
    "max_abs_error",
    "rms_error",
    "abs_error_sum",
    "peak_abs_input",
    "peak_abs_feedforward",
    "saturated_samples",
)


@njit(cache=True)
def _trial_records(e, u, u_ff, u_next, out):  # pragma: no cover - compiled
    """max |e|, sum e^2, max |u|, max |u_ff| per joint into ``out`` (4, n), in one pass.

    Returns whether every value of the four arrays is finite (when not, the caller uses the
    NumPy reductions, whose NaN semantics the records keep).
    """
    N, n = e.shape
    finite = True
    for j in range(n):
        for r in range(4):
            out[r, j] = 0.0
    for k in range(N):
        for j in range(n):
            x, a, b, c = e[k, j], u[k, j], u_ff[k, j], u_next[k, j]
            if not (np.isfinite(x) and np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
                finite = False
            x2 = abs(x)
            if x2 > out[0, j]:
                out[0, j] = x2
            out[1, j] += x * x
            if abs(a) > out[2, j]:
                out[2, j] = abs(a)
            if abs(b) > out[3, j]:
                out[3, j] = abs(b)
    return finite


def _records(e, u, u_ff, u_next):
    """The per-trial records of :func:`run_learning` and whether the next input is finite."""
    out = np.empty((4, e.shape[1]))
    arrays = [np.ascontiguousarray(x, dtype=float) for x in (e, u, u_ff, u_next)]
    if arrays[3].shape == arrays[0].shape and _trial_records(*arrays, out):
        return out[0], np.sqrt(out[1] / e.shape[0]), out[2], out[3], True
    return (
        np.abs(e).max(axis=0),
        np.sqrt(np.mean(e**2, axis=0)),
        np.abs(u).max(axis=0),
        np.abs(u_ff).max(axis=0),
        bool(np.all(np.isfinite(u_next))),
    )


@dataclass
class LearningRun:
    """What a learning run leaves behind.

    Attributes
    ----------
    plant : str
        Plant name.
    law : str
        Law name.
    records : dict of str to (K, n) arrays
        One row per completed iteration, keys :data:`RECORD_KEYS` and the law's own
        ``diagnostics`` (keys of its updates' info: the paper's law's ``M``, ``M1``, ``M2``,
        the schedule values the trial's error sums select). ``abs_error_sum`` is the
        law's |se| (eq. 13 in the law's convention), or |sum e dt| for laws without one;
        ``peak_abs_input`` is max |u| (feedforward + feedback), ``peak_abs_feedforward``
        max |u_ff| over the trial (rad/s^2);
        ``saturated_samples`` counts the samples whose torque was clipped, per joint.
    saturated_samples : (K,) int array
    trials : dict of int to TrialData
        Full signals of the kept iterations (1-based).
    torques : dict of int to (N, n) arrays
        Joint torques of the kept iterations (nonlinear plant).
    stopped : str or None
        Why the run stopped early, if it did (a sentence for people).
    stop : StopReason or None
        The same as a value for programs.
    peak_torque : (K, n) array
        max |tau| over each trial, per joint (N m), when the plant reports its torque
        (nonlinear plant), else empty.
    effort : dict of str to (K, n) arrays
        ``"robot"`` and ``"patient"``: int |tau| dt per iteration and joint (N m s), when the
        plant reports its torque (nonlinear plant; patient zeros without a patient), else
        empty (:mod:`exo_ilc.sim.human`).
    """

    plant: str
    law: str
    records: dict = field(default_factory=dict)
    saturated_samples: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    trials: dict = field(default_factory=dict)
    torques: dict = field(default_factory=dict)
    stopped: str | None = None
    effort: dict = field(default_factory=dict)
    stop: StopReason | None = None
    peak_torque: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def interrupted(self) -> bool:
        """Whether the user stopped the run."""
        return self.stop is StopReason.INTERRUPTED

    @property
    def learned(self) -> bool:
        """Whether the run stopped because every joint was within its stop tolerance."""
        return self.stop is StopReason.LEARNED

    @property
    def iterations(self) -> int:
        """Completed iterations."""
        return len(self.records.get("max_abs_error", ()))

    def first_within(self, tolerance: float) -> list[int | None]:
        """Per joint, the first iteration whose max |e| is within ``tolerance`` (or None).

        Parameters
        ----------
        tolerance : float
            Max |e| (rad) a trial must reach.
        """
        err = self.records["max_abs_error"]
        out = []
        for j in range(err.shape[1]):
            hits = np.flatnonzero(err[:, j] <= tolerance)
            out.append(int(hits[0]) + 1 if hits.size else None)
        return out


def run_learning(
    plant: Plant,
    law: LearningLaw,
    feedback: PDFeedback,
    reference: Reference,
    iterations: int,
    keep: Iterable[int] = (),
    initial_offset=None,
    eta_for: Callable[[int], np.ndarray] | None = None,
    offset_for: Callable[[int], np.ndarray] | None = None,
    measure: Callable[[int, TrialData], TrialData] | None = None,
    progress: bool | str = False,
    patient=None,
    before_trial: Callable[[int, Plant], None] | None = None,
    stop_within: float | None = None,
) -> LearningRun:
    """Run K iterations of open-closed ILC.

    Parameters
    ----------
    plant : Plant
    law : LearningLaw
    feedback : PDFeedback
        Current-trial feedback (inside the plant's loop).
    reference : Reference
    iterations : int
        K >= 1.
    keep : iterable of int
        Iterations (1-based) whose full signals are kept; the first and last always are.
    initial_offset : (n,) array_like, optional
        Offset added to q_d(0) at the start of every trial (default none: assumption A3).
    eta_for : callable, optional
        ``eta_for(k)`` gives the disturbance samples of iteration k (trial-varying
        disturbances); default the plant's own.
    offset_for : callable, optional
        ``offset_for(k)`` gives the initial position offset of iteration k (overrides
        ``initial_offset``).
    measure : callable, optional
        ``measure(k, data)`` returns what the learning law sees (e.g. with sensor noise);
        records are computed from the true data.
    progress : bool or str
        Show a progress bar (a string is used as its label).
    patient : Patient, optional
        A patient with voluntary torque (:class:`exo_ilc.sim.human.Patient`): started on the
        plant, asked ``torque_for(k)`` before trial k (the plant's ``tau_patient``) and told
        ``observe(k, data, robot_torque)`` after it.
    before_trial : callable, optional
        ``before_trial(k, plant)`` is called before iteration k runs (a scenario hook that
        changes the plant between trials, e.g. effort limits falling with fatigue).
    stop_within : float, optional
        Stop after the first trial whose max |e| is within this (rad) on every joint; the run
        says so (``stop`` :attr:`StopReason.LEARNED`, ``stopped`` "stopped at trial k: every
        joint within ... rad") and that trial's signals are kept. Default: every iteration.

    Returns
    -------
    LearningRun
    """
    if not isinstance(iterations, int | np.integer) or iterations < 1:
        raise ExoIlcInputError(f"iterations must be a positive integer, got {iterations!r}")
    if stop_within is not None and not (np.isfinite(stop_within) and stop_within > 0):
        raise ExoIlcInputError(f"stop tolerance must be a positive number, got {stop_within!r}")
    keep = {int(k) for k in keep} | {1, int(iterations)}
    n = reference.n
    offset = np.zeros(n) if initial_offset is None else np.asarray(initial_offset, float)
    if offset.shape != (n,):
        raise ExoIlcInputError(f"initial offset must have shape ({n},), got {offset.shape}")
    run = LearningRun(plant=plant.name, law=law.name)
    diagnostics = tuple(getattr(law, "diagnostics", ()))
    if patient is not None:
        patient.start(plant, reference)
    u_ff = law.initial(reference.t, reference.q, reference.qd, reference.qdd)
    label = progress if isinstance(progress, str) else f"{law.name} on {plant.name}"
    bar = tqdm(
        range(1, iterations + 1), desc=label, disable=not progress, leave=False, mininterval=0.5
    )
    first_note = ""
    if getattr(plant, "engine", None) == "compiled":  # its first trial may compile
        first_note = "trial 1 compiles the numba kernels unless cached: time left from trial 2"
        bar.set_postfix_str(first_note, refresh=True)
    step = _Iteration(
        plant, law, feedback, reference, offset, offset_for, eta_for, measure, patient, before_trial
    )
    history = _learn(run, step, u_ff, bar, keep, stop_within, bool(first_note))
    bar.close()
    _store_records(run, history, n, diagnostics)
    return run


@dataclass(frozen=True)
class _Trial:
    """One completed iteration: its rows of the records and what the run keeps of it."""

    rows: dict  # the iteration's row of every RECORD_KEYS record, (n,) each
    saturated: object  # the plant's count of saturated samples
    effort: dict | None  # "robot", "patient": int |tau| dt per joint, with a torque
    data: TrialData
    torque: np.ndarray | None
    controller: object  # the law's new controller for the plant, or None
    finite_next: bool  # whether the next feedforward is finite


@dataclass(frozen=True)
class _Iteration:
    """One trial of the plant and the law's update after it (see :func:`run_learning`)."""

    plant: Plant
    law: LearningLaw
    feedback: PDFeedback
    reference: Reference
    offset: np.ndarray
    offset_for: Callable | None
    eta_for: Callable | None
    measure: Callable | None
    patient: object
    before_trial: Callable | None

    def __call__(self, k: int, u_ff: np.ndarray) -> tuple[_Trial, np.ndarray]:
        """Trial ``k`` with feedforward ``u_ff``: its record and the next feedforward."""
        plant, reference, patient = self.plant, self.reference, self.patient
        n, dt = reference.n, reference.dt
        off = self.offset if self.offset_for is None else np.asarray(self.offset_for(k), float)
        x0 = (reference.q[0] + off, reference.qd[0].copy())
        eta = None if self.eta_for is None else self.eta_for(k)
        extra = {} if patient is None else {"tau_patient": patient.torque_for(k)}
        if self.before_trial is not None:
            self.before_trial(k, plant)
        result = plant.run_trial(u_ff, reference, self.feedback, x0=x0, eta=eta, **extra)
        data = result.data
        effort = None
        if result.torque is not None:
            tau_p = extra.get("tau_patient", np.zeros_like(result.torque))
            effort = {
                "robot": np.trapezoid(np.abs(result.torque), data.t, axis=0),
                "patient": np.trapezoid(np.abs(tau_p), data.t, axis=0),
            }
        if patient is not None:
            patient.observe(k, data, result.torque)
        seen = data if self.measure is None else self.measure(k, data)
        update = self.law.update(seen)
        e = data.e
        se = update.info.get("se")
        mask = data.saturated
        max_e, rms_e, peak_u, peak_ff, finite_next = _records(e, data.u, data.u_ff, update.u_ff)
        rows = {
            "max_abs_error": max_e,
            "rms_error": rms_e,
            "abs_error_sum": np.abs(se if se is not None else e.sum(axis=0) * dt),
            "peak_abs_input": peak_u,
            "peak_abs_feedforward": peak_ff,
            "saturated_samples": np.zeros(n) if mask is None else mask.sum(axis=0),
        }
        # the law's own diagnostics (the paper's law: its schedule values)
        for key in tuple(getattr(self.law, "diagnostics", ())):
            rows[key] = np.asarray(update.info.get(key, np.full(n, np.nan)), float)
        trial = _Trial(
            rows=rows,
            saturated=result.saturated_samples,
            effort=effort,
            data=data,
            torque=result.torque,
            controller=update.controller,
            finite_next=finite_next,
        )
        return trial, update.u_ff


def _keep_signals(run: LearningRun, k: int, trial: _Trial) -> None:
    run.trials[k] = trial.data
    if trial.torque is not None:
        run.torques[k] = trial.torque


def _learn(run, step, u_ff, bar, keep, stop_within, first_note) -> list[_Trial]:
    """The loop over ``bar``'s iterations; the completed trials, the reason it ended in ``run``.

    A signal (Ctrl-C, SIGTERM) may land anywhere in the loop, in the trial, the update or the
    bookkeeping: an iteration's trial is appended in one step once it is complete, so the
    records stay whole and every completed iteration is kept.
    """
    history = []  # one entry per completed iteration, appended in one step
    try:
        for k in bar:
            try:
                trial, u_next = step(k, u_ff)
            except SimulationDiverged as exc:
                run.stop, run.stopped = StopReason.DIVERGED, f"iteration {k}: {exc}"
                break
            if k in keep:
                _keep_signals(run, k, trial)
            history.append(trial)
            trial_done()
            if first_note and k == 1:
                bar.set_postfix_str("", refresh=False)
            u_ff = u_next
            if trial.controller is not None:
                step.plant.use_controller(trial.controller)
            if not trial.finite_next:
                run.stop = StopReason.NON_FINITE
                run.stopped = f"iteration {k}: the law produced a non-finite feedforward"
                break
            if stop_within is not None and np.all(trial.rows["max_abs_error"] <= stop_within):
                run.stop = StopReason.LEARNED
                run.stopped = f"stopped at trial {k}: every joint within {stop_within:g} rad"
                _keep_signals(run, k, trial)  # the last trial, kept as the last always is
                break
    except KeyboardInterrupt:
        run.stop = StopReason.INTERRUPTED
        run.stopped = f"interrupted by the user during iteration {len(history) + 1}"
        for kept in (run.trials, run.torques):  # a trial stored just before the signal
            for k in [k for k in kept if k > len(history)]:
                del kept[k]
    return history


def _store_records(run: LearningRun, history: list[_Trial], n: int, diagnostics=()) -> None:
    """The records of the completed trials into ``run`` (one row per trial)."""
    keys = (*RECORD_KEYS, *diagnostics)
    run.records = {key: np.array([h.rows[key] for h in history]).reshape(-1, n) for key in keys}
    run.saturated_samples = np.array([h.saturated for h in history], dtype=int)
    if history and history[0].effort is not None:
        run.peak_torque = np.array([np.abs(h.torque).max(axis=0) for h in history])
        run.effort = {
            who: np.array([h.effort[who] for h in history]).reshape(-1, n)
            for who in ("robot", "patient")
        }
