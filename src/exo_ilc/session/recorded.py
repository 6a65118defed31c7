"""The reading side of a session: its records, stored trials and feedforwards (:class:`Recorded`).

What other folders and modules read of a session goes through these methods of
:class:`~exo_ilc.session.session.Session` (which inherits them): the records
(:meth:`Recorded.records`), the trials the law learns from (:meth:`Recorded.learnable`,
:meth:`Recorded.trials`), one stored trial as recorded (:meth:`Recorded.trial_table`) or on
the reference grid with the feedforward it ran (:meth:`Recorded.recorded_trial`), a stored
feedforward (:meth:`Recorded.feedforward`), a trial's movement measures
(:meth:`Recorded.movement`) and the status. Every stored file is checked by the sha256
recorded for it as it is read.
"""

from __future__ import annotations

from exo_ilc.control.base import TrialData
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import table_text
from exo_ilc.report.movement import trial_measures
from exo_ilc.session.formats import Feedforward, read_feedforward
from exo_ilc.session.ingest import trial_data
from exo_ilc.session.parsed import read_trial_csv
from exo_ilc.session.status import SessionStatus

__all__ = ["Recorded", "movement_measures"]


def movement_measures(data: TrialData) -> dict:
    """The clinical movement measures of a trial on the reference grid (``record["movement"]``).

    Parameters
    ----------
    data : TrialData
        The trial on the session's grid (uniform samples).

    Returns
    -------
    dict or None
        :func:`exo_ilc.report.movement.trial_measures` of ``data.t`` and ``data.q``: per
        joint ``range_of_motion`` (rad) and ``peak_joint_speed`` (rad/s); ``peak_speed``
        (rad/s), ``sparc``, ``ldlj`` and ``ldlj_amplitude`` (None without movement). None
        for a grid too short to measure (fewer than 8 samples).
    """
    try:
        return trial_measures(data.t, data.q)
    except ExoIlcInputError:
        return None


class Recorded:
    """What a session has recorded, read and checked (a base of :class:`Session`).

    It reads through ``self.store`` (:class:`~exo_ilc.session.store.SessionStore`) and
    puts trials on ``self.reference``'s grid with ``self.feedback``, ``self.model`` and
    ``self.limits``; :class:`~exo_ilc.session.session.Session` provides them.
    """

    def _state(self) -> list[dict]:
        records = self.store.records()
        self.store.recover(self.meta, records)
        return records

    def records(self) -> list[dict]:
        """Every trial record (under the lock, after recovery).

        Returns
        -------
        list of dict
            ``records/<k>.json`` in order, checked key by key
            (:func:`~exo_ilc.session.schema.check_record`).
        """
        with self.store.lock(self.wait):
            return self._state()

    def learnable(self, records: list[dict] | None = None, exclusions=None) -> list[dict]:
        """The records of the trials the law learns from: accepted, not excluded, oldest first.

        Parameters
        ----------
        records : list of dict, optional
            Every record (read, without the lock, when not given).
        exclusions : list of dict, optional
            The exclusions (read when not given).

        Returns
        -------
        list of dict
        """
        records = self.store.records() if records is None else records
        exclusions = self.store.exclusions() if exclusions is None else exclusions
        excluded = {x["trial"] for x in exclusions}
        return [r for r in records if r["accepted"] and r["trial"] not in excluded]

    def feedforward(self, name: str, records: list[dict] | None = None) -> Feedforward:
        """A stored feedforward, checked by the sha256 the session recorded for it.

        Parameters
        ----------
        name : str
            Session-relative name (``feedforward/ff_<k>.csv``, a record's
            ``ran_feedforward`` or ``next_feedforward``).
        records : list of dict, optional
            Every record (read when not given): where the hashes are.

        Returns
        -------
        Feedforward
        """
        records = self.store.records() if records is None else records
        sha = self.store.known_hashes(self.meta, records).get(name)
        return read_feedforward(
            self.store.path(name), self.store.read_checked(name, sha), self.joints
        )

    def trial_table(self, record: dict):
        """A stored trial file as recorded (its own samples and columns).

        Parameters
        ----------
        record : dict
            The trial's record (the file is checked by its ``sha256``).

        Returns
        -------
        exo_ilc.io.Table
        """
        name = f"trials/{record['sha256']}.csv"
        raw = self.store.read_checked(name, record["sha256"])
        path = self.store.path(name)
        return read_trial_csv(path, text=table_text(path, raw), joints=self.joints)

    def trial_data(self, table, ran: Feedforward, how: list | None = None) -> TrialData:
        """A trial table on the reference grid as the law sees it (``u_ff`` = what it ran).

        Parameters
        ----------
        table : exo_ilc.io.Table
            A trial file as read (:meth:`trial_table`).
        ran : Feedforward
            The feedforward the trial ran.
        how : list, optional
            Appended with how the signals got onto the grid
            (:func:`~exo_ilc.session.ingest.trial_data`).

        Returns
        -------
        TrialData
        """
        return trial_data(
            table, self.reference, ran.u_ff, self.feedback, self.model, self.limits, how
        )

    def recorded_trial(self, record: dict, records: list[dict] | None = None) -> TrialData:
        """The stored trial of ``record`` on the reference grid, with the feedforward it ran.

        Parameters
        ----------
        record : dict
            One of :meth:`records` (the trial is checked by its sha256 as it is read).
        records : list of dict, optional
            Every record of the session (read again when not given).

        Returns
        -------
        TrialData
        """
        records = self.store.records() if records is None else records
        ran = self.feedforward(record["ran_feedforward"], records)
        return self.trial_data(self.trial_table(record), ran)

    def movement(self, record: dict, records: list[dict] | None = None) -> dict:
        """A trial's clinical movement measures (:func:`movement_measures`).

        The record's own ``movement`` (computed when the trial was added); for a record
        written before records held it, computed now from the stored trial.

        Parameters
        ----------
        record : dict
        records : list of dict, optional
            Every record (read when needed and not given).

        Returns
        -------
        dict or None
        """
        if "movement" in record:
            return record["movement"]
        return movement_measures(self.recorded_trial(record, records))

    def trials(self) -> list[TrialData]:
        """The trials the law learns from as it sees them: accepted, not excluded, oldest first.

        Each is checked by its sha256. A rejected trial (growth, a refused update) and a
        trial the therapist excluded are left out.
        """
        records = self.store.records()
        return [self.recorded_trial(r, records) for r in self.learnable(records)]

    def next_feedforward(self) -> Feedforward:
        """The feedforward the next trial must run (``DIR/next_feedforward.csv``)."""
        with self.store.lock(self.wait):
            records = self._state()
            return self.feedforward(self.store.current_feedforward(self.meta, records), records)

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
