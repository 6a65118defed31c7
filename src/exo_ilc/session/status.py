"""What a session shows: the result of an ``add``, the status table, JSON and figure."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "AddResult",
    "TrialRow",
    "SessionStatus",
    "printable_name",
    "exclusion_message",
    "FIGURE_FORMATS",
]

#: The legend labels of a session that names no joints (the paper's arm).
PAPER_JOINT_LABELS = ("q1 shoulder abduction", "q2 shoulder flexion", "q3 elbow flexion")
#: The figure formats ``status --figure`` writes, by the file's extension.
FIGURE_FORMATS = ("png", "pdf", "svg")


def printable_name(name: str) -> str:
    r"""A file name as one line of text: control characters (a newline ...) escaped.

    Parameters
    ----------
    name : str
        A file name as the user gave it.

    Returns
    -------
    str

    Examples
    --------
    >>> printable_name("a\nb.csv")
    'a\\nb.csv'
    """
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in name)


def exclusion_message(exclusion: dict) -> str:
    """One line for the terminal about :meth:`Session.exclude`'s result.

    Parameters
    ----------
    exclusion : dict
        What :meth:`~exo_ilc.session.session.Session.exclude` returned.
    """
    x = exclusion
    reason = printable_name(x["reason"])
    if not x.get("new", True):
        return f"trial {x['trial']} was already excluded ({x['time']}: {reason}); nothing changed"
    return (
        f"trial {x['trial']} excluded from the learning ({reason}); next_feedforward.csv = "
        f"{x['next_feedforward']}"
    )


def _cell(name: str) -> str:
    """A file name as one Markdown table cell (``|`` escaped)."""
    return printable_name(name).replace("|", "\\|")


@dataclass(frozen=True)
class AddResult:
    """What :meth:`Session.add` did.

    Attributes
    ----------
    trial : int
        The trial's number in the session.
    accepted : bool
        Whether it advanced the session.
    reason : str or None
        Why not.
    duplicate : bool
        The same file (sha256) was already in the session; nothing changed.
    record : dict
        The trial's record.
    file : str
        Name of the file given.
    """

    trial: int
    accepted: bool
    reason: str | None
    duplicate: bool
    record: dict
    file: str = ""

    def message(self) -> str:
        """One line for the terminal."""
        r = self.record
        if self.duplicate:
            return (
                f"{printable_name(self.file or r['file'])}: already in the session as trial "
                f"{self.trial} "
                "(same sha256); "
                "nothing changed"
            )
        err = ", ".join(f"{x:.3g}" for x in r["max_abs_error"])
        verdict = "accepted" if self.accepted else f"not accepted ({self.reason})"
        return (
            f"trial {self.trial} ({printable_name(r['file'])}): max |e| = {err} rad; {verdict}; "
            f"next_feedforward.csv = {r['next_source']}"
        )


@dataclass(frozen=True)
class TrialRow:
    """One row of the status table (see :meth:`SessionStatus.table`).

    Attributes
    ----------
    trial : int
        Trial number (1-based).
    file : str
        The trial file's session-relative name.
    sha256 : str
        sha256 of the trial file as received (hex).
    accepted : bool
        Whether the trial was used for learning.
    reason : str or None
        Why it was not (None when accepted).
    max_abs_error, rms_error : list of float
        Per joint (rad).
    peak_torque : list of float
        Per joint max |tau| (N m).
    torque_source : str
        ``measured``, or how the torque was computed when the file had none.
    next_source : str
        What produced the feedforward issued after this trial.
    excluded : str or None
        The therapist's reason when the trial was excluded from the learning.
    ran_feedforward : str or None
        Session-relative feedforward the trial ran.
    departure : float or None
        How far (rad) its error departed from the error predicted for it (None: no
        prediction).
    movement : dict or None
        The trial's clinical movement measures (``docs/movement-measures.md``): per joint
        ``range_of_motion`` (rad) and ``peak_joint_speed`` (rad/s), ``peak_speed`` (rad/s),
        ``sparc``, ``ldlj``, ``ldlj_amplitude``; None for a record written before records
        held them.
    """

    trial: int
    file: str
    sha256: str
    accepted: bool
    reason: str | None
    max_abs_error: list
    rms_error: list
    peak_torque: list
    torque_source: str
    next_source: str
    excluded: str | None = None
    ran_feedforward: str | None = None
    departure: float | None = None
    movement: dict | None = None


_ROW_KEYS = (
    "trial",
    "file",
    "sha256",
    "accepted",
    "reason",
    "max_abs_error",
    "rms_error",
    "peak_torque",
    "torque_source",
    "next_source",
    "ran_feedforward",
    "departure",
    "movement",
)


@dataclass
class SessionStatus:
    """The session's trials and what runs next.

    Attributes
    ----------
    root : Path
    law : str
    trials : list of TrialRow
    next_feedforward : str
        Session-relative file the next trial runs.
    next_source : str
        Where it came from ("initial", an update, or a fallback).
    tolerance : float
        rad (for the figure).
    joints : tuple of str
        The session's joints, in order (empty: ``session.json`` names none, the paper's
        three).
    """

    root: Path
    law: str
    trials: list = field(default_factory=list)
    next_feedforward: str = ""
    next_source: str = ""
    tolerance: float = 1e-3
    joints: tuple = ()

    @classmethod
    def from_records(
        cls, root, law: str, meta: dict, records: list, tolerance: float, exclusions=()
    ):
        """The status of a session from its metadata and records.

        Parameters
        ----------
        root : Path
            The session folder.
        law : str
            The session's law.
        meta : dict
            ``session.json``.
        records : list of dict
            The trial records, in order.
        tolerance : float
            rad.
        exclusions : list of dict
            The therapist's exclusions, in order.

        Returns
        -------
        SessionStatus
        """
        why = {x["trial"]: x["reason"] for x in exclusions}
        rows = [
            TrialRow(**{k: r.get(k) for k in _ROW_KEYS}, excluded=why.get(r["trial"]))
            for r in records
        ]
        nxt = records[-1]["next_feedforward"] if records else meta["initial_feedforward"]
        src = records[-1]["next_source"] if records else "the law's initial feedforward"
        latest = [x for x in exclusions if x["after_trial"] == len(records)]
        if latest and latest[-1]["next_feedforward"] != nxt:  # it changed what runs next
            nxt = latest[-1]["next_feedforward"]
            src = f"trial {latest[-1]['trial']} excluded: the feedforward it ran"
        joints = tuple(meta.get("arm", {}).get("joints") or ())
        return cls(root, law, rows, nxt, src, tolerance=tolerance, joints=joints)

    @property
    def n_joints(self) -> int:
        """The number of joints (of the names, else of the first trial's errors, else 3)."""
        if self.joints:
            return len(self.joints)
        return len(self.trials[0].max_abs_error) if self.trials else len(PAPER_JOINT_LABELS)

    def joint_labels(self) -> tuple[str, ...]:
        """One legend label per joint: ``q1 shoulder abduction`` ... (``qJ`` and the name)."""
        n = self.n_joints
        if not self.joints:
            return PAPER_JOINT_LABELS if n == 3 else tuple(f"q{j + 1}" for j in range(n))
        return tuple(f"q{j + 1} {name.replace('_', ' ')}" for j, name in enumerate(self.joints))

    @property
    def best_trial(self) -> int | None:
        """The trial with the smallest worst-joint max |e| (excluded trials left out)."""
        rows = [r for r in self.trials if r.excluded is None]
        if not rows:
            return None
        return min(rows, key=lambda r: max(r.max_abs_error)).trial

    def to_json(self) -> dict:
        """The ``status --json`` document.

        Its keys are ``trials`` (each with ``trial``, ``accepted``, ``max_abs_error`` ...,
        per-joint lists in the order of ``joints``, and ``movement``: the trial's movement
        measures, null for a record older than them), ``next_feedforward``, ``best_trial`` and
        ``joints`` (the session's joint names; empty for a session that names none: the
        paper's three).
        """
        return {
            "session": str(self.root),
            "law": self.law,
            "trials": [asdict(r) for r in self.trials],
            "next_feedforward": self.next_feedforward,
            "next_source": self.next_source,
            "best_trial": self.best_trial,
            "joints": list(self.joints),
        }

    def table(self) -> str:
        """The status table (Markdown)."""
        n = self.n_joints
        errors = [f"max abs e{j + 1}" for j in range(n)]
        errors[-1] += " (rad)"
        lines = [f"session {self.root} - law {self.law}"]
        if self.joints:
            names = ", ".join(f"e{j + 1} {name}" for j, name in enumerate(self.joints))
            lines.append(f"{n} joints: {names}")
        lines += [
            "",
            f"| trial | file | {' | '.join(errors)} | RMS e (rad) | peak abs tau (N m) | result |",
            "|" + "---|" * (n + 5),
        ]
        for r in self.trials:
            rms = float(np.sqrt(np.mean(np.square(r.rms_error))))
            tau = " / ".join(f"{x:.3g}" for x in r.peak_torque)
            tau += "" if r.torque_source == "measured" else " (computed)"
            result = "accepted" if r.accepted else f"rejected: {r.reason}"
            if r.excluded is not None:
                result = f"excluded: {r.excluded} ({result})"
            e = " | ".join(f"{x:.3g}" for x in r.max_abs_error)
            result = printable_name(result).replace("|", "/")
            lines.append(f"| {r.trial} | {_cell(r.file)} | {e} | {rms:.3g} | {tau} | {result} |")
        if not self.trials:
            lines.append("| - | (no trials yet) |" + " |" * (n + 3))
        else:
            lines += ["", *self.movement_table()]
        lines += ["", f"next trial runs {self.next_feedforward}: {self.next_source}"]
        return "\n".join(lines)

    def movement_table(self) -> list[str]:
        """The movement measures per trial, as Markdown lines (``-``: not recorded).

        Range of motion per joint (degrees), peak joint-space speed (rad/s), SPARC and LDLJ
        (speed form); ``docs/movement-measures.md`` defines them.
        """
        n = self.n_joints
        rom = [f"ROM q{j + 1}" for j in range(n)]
        rom[-1] += " (deg)"
        lines = [
            "movement: range of motion, peak speed, smoothness (SPARC, LDLJ: closer to 0 is "
            "smoother)",
            "",
            f"| trial | {' | '.join(rom)} | peak speed (rad/s) | SPARC | LDLJ |",
            "|" + "---|" * (n + 4),
        ]

        def num(x, fmt=".3g") -> str:
            return "-" if x is None else format(x, fmt)

        for r in self.trials:
            m = r.movement or {}
            roms = m.get("range_of_motion") or [None] * n
            cells = [num(None if x is None else float(np.rad2deg(x))) for x in roms]
            cells += [num(m.get("peak_speed")), num(m.get("sparc"), ".3f")]
            cells.append(num(m.get("ldlj"), ".3f"))
            lines.append(f"| {r.trial} | {' | '.join(cells)} |")
        return lines

    def figure(self):
        """Figure of max |e| per joint per trial (log scale); rejected trials as crosses."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.5, 4.2), layout="constrained")
        ax = fig.subplots()
        if self.trials:
            k = np.array([r.trial for r in self.trials])
            err = np.array([r.max_abs_error for r in self.trials])
            ok = np.array([r.accepted and r.excluded is None for r in self.trials])
            names = self.joint_labels()
            if len(names) != err.shape[1]:  # records of another arm: number the joints
                names = tuple(f"q{j + 1}" for j in range(err.shape[1]))
            for j in range(err.shape[1]):
                ax.semilogy(k, err[:, j], "-", color=f"C{j}", lw=1, label=names[j])
                ax.semilogy(k[ok], err[ok, j], "o", color=f"C{j}", ms=4)
                if (~ok).any():
                    ax.semilogy(k[~ok], err[~ok, j], "x", color="k", ms=7, mew=1.5)
            if (~ok).any():
                ax.plot([], [], "x", color="k", label="rejected or excluded")
            ax.set_xticks(k if k.size <= 20 else k[:: max(1, k.size // 10)])
        ax.axhline(self.tolerance, color="k", ls="--", lw=1, label=f"{self.tolerance:g} rad")
        ax.set_xlabel("trial")
        ax.set_ylabel("max |e_i| over the trial (rad)")
        ax.set_title(f"Error per trial - session {self.root.name!r}, law {self.law}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small", ncol=2 if self.n_joints > 4 else 1)
        return fig

    def save_figure(self, path: str | os.PathLike | None = None) -> Path | None:
        """Write :meth:`figure` atomically, in the format its extension names.

        Parameters
        ----------
        path : str or os.PathLike, optional
            A ``.png``, ``.pdf`` or ``.svg`` file (default ``DIR/status.png``).

        Returns
        -------
        Path or None
            The file written; None when no ``path`` was given and the session folder cannot
            be written (an archived, read-only session: nothing is written).

        Raises
        ------
        ExoIlcInputError
            ``path`` has another extension (or none), or exists and is not a regular file.
        """
        import io

        from exo_ilc.errors import ExoIlcInputError
        from exo_ilc.io import atomic_write_bytes

        if path is None:
            target = self.root / "status.png"
            if not os.access(self.root, os.W_OK):
                return None
        else:
            target = Path(path)
        fmt = target.suffix.lower().lstrip(".")
        if fmt not in FIGURE_FORMATS:
            raise ExoIlcInputError(
                f"--figure {str(target)!r}: name a .png, .pdf or .svg file (the extension "
                "chooses the format)"
            )
        if target.exists() and not target.is_file():
            raise ExoIlcInputError(f"--figure {str(target)!r}: exists and is not a regular file")
        buf = io.BytesIO()
        meta = {"Date": None} if fmt == "svg" else {}
        self.figure().savefig(buf, format=fmt, dpi=120, metadata=meta)
        return atomic_write_bytes(target, buf.getvalue())
