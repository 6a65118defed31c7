"""The learning side of a session: a recorded trial in, judged, the next feedforward out.

:class:`Intake` (a base of :class:`~exo_ilc.session.session.Session`) holds ``add``,
``add_many`` and ``check_trial``: a trial file is read and checked first
(:meth:`Intake.incoming`), then, under the lock, judged (a repeat, a departure from its
prediction, growth: :mod:`exo_ilc.session.safety`), the law updates on it, and its record is
written (:func:`trial_record`, the one place a record is made) after the files it names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import read_text_table, read_trial_csv
from exo_ilc.session import safety
from exo_ilc.session.formats import sha256_hex, utc_now
from exo_ilc.session.ingest import (
    check_positions,
    check_trial_values,
    growth_verdict,
    on_grid,
    trial_summary,
)
from exo_ilc.session.parsed import keep_parse, trial_reader
from exo_ilc.session.recorded import movement_measures
from exo_ilc.session.status import AddResult

__all__ = ["Incoming", "Intake", "trial_record"]


@dataclass(frozen=True)
class Incoming:
    """A trial file read and checked, not yet in the session.

    Attributes
    ----------
    path : Path
        The file as given.
    raw : bytes
        Its bytes (stored unchanged).
    sha : str
        Their sha256 (hex).
    table : exo_ilc.io.Table
        The file as read.
    """

    path: Path
    raw: bytes
    sha: str
    table: object


def trial_record(item: Incoming, k: int, data, how: list, verdict: dict) -> dict:
    """The record of trial ``k`` (``records/<k>.json``, checked on read by ``schema.check_record``).

    Parameters
    ----------
    item : Incoming
        The trial file.
    k : int
        Its number in the session.
    data : TrialData
        The trial on the grid.
    how : list of str
        How it got onto the grid (:func:`~exo_ilc.session.ingest.trial_data`).
    verdict : dict
        ``ran_feedforward``, ``reason``, ``next_feedforward``, ``next_sha256``,
        ``next_source``, ``departure``, ``next_prediction_sha256`` and ``law_info``.

    Returns
    -------
    dict
    """
    departure = verdict["departure"]
    return {
        "trial": k,
        "file": item.path.name,
        "sha256": item.sha,
        "bytes": len(item.raw),
        "added": utc_now(),
        **trial_summary(item.table, data, how),
        "movement": movement_measures(data),
        "ran_feedforward": verdict["ran_feedforward"],
        "accepted": verdict["reason"] is None,
        "reason": verdict["reason"],
        "next_feedforward": verdict["next_feedforward"],
        "next_sha256": verdict["next_sha256"],
        "next_source": verdict["next_source"],
        "departure": None if math.isnan(departure) else departure,
        "next_prediction_sha256": verdict["next_prediction_sha256"],
        "law_info": verdict["law_info"],
    }


class Intake:
    """Adding recorded trials to a session (a base of :class:`Session`)."""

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
        self.incoming(Path(trial_path))

    def incoming(self, path: Path) -> Incoming:
        """A trial file read and checked against the session (nothing is written).

        Parameters
        ----------
        path : Path
            Trial CSV.

        Returns
        -------
        Incoming
        """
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
        return Incoming(path, raw, sha256_hex(raw), table)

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
                incoming.append(self.incoming(path))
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

    def _add_locked(self, item: Incoming, records: list[dict]) -> AddResult:
        """Add one checked trial (the lock held, ``records`` current)."""
        seen = [r for r in records if r["sha256"] == item.sha]  # kept out, then the same again:
        repeat = bool(seen) and seen[-1] is records[-1] and safety.kept_out(seen[-1])
        if seen and not repeat:
            r = seen[0]
            return AddResult(r["trial"], r["accepted"], r["reason"], True, r, item.path.name)
        exclusions = self.store.exclusions()
        if self._law_seen != (len(records), len(exclusions)):
            self._law = None  # another process changed the session: rebuild from the records
        ran_name = self.store.current_feedforward(self.meta, records, exclusions)
        how: list = []
        data = self.trial_data(item.table, self.feedforward(ran_name, records), how)
        k = len(records) + 1
        excluded = {x["trial"] for x in exclusions}
        kept = [r for r in records if r["trial"] not in excluded]
        verdict, files = self._verdict(k, data, ran_name, records, kept, repeat)
        record = trial_record(item, k, data, how, verdict)
        # Writes: content first (named by nothing yet), then the record (commit point),
        # then what is derived from the records.
        self.store.commit_trial(item.sha, item.raw, files, k, record)
        # Its parse is the stored copy's: the next process reads the numbers, not the CSV.
        stored = self.store.path(f"trials/{item.sha}.csv")
        keep_parse(stored, item.raw.decode(), trial_reader(self.joints), item.table)
        self.store.recover(self.meta, [*records, record])
        self._law_seen = (k, len(exclusions))
        reason = verdict["reason"]
        return AddResult(k, reason is None, reason, False, record, item.path.name)

    def _verdict(self, k, data, ran_name, records, kept, repeat) -> tuple[dict, dict]:
        """Judge trial ``k``, update the law on it: what its record says, the files to write."""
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
        files = {} if new_ff is None else {next_name: new_ff}
        if pred is not None:
            files[safety.prediction_name(next_name)] = pred
        verdict = {
            "ran_feedforward": ran_name,
            "reason": reason,
            "next_feedforward": next_name,
            "next_sha256": sha256_hex(new_ff) if new_ff is not None else hashes.get(next_name),
            "next_source": next_source,
            "departure": departure,
            "next_prediction_sha256": None if pred is None else sha256_hex(pred),
            "law_info": law_info if new_ff is not None else None,
        }
        return verdict, files
