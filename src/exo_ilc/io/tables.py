"""exo-ilc's table formats: CSV and OpenSim .mot/.sto, the one reader of references and trials.

Readers are strict: every problem is one :class:`~exo_ilc.errors.ExoIlcInputError` line naming
the file, the line or sample and the column. Nothing here knows about sessions, joints' limits
or references' derivatives.

Columns of a joint's signal are named by number or by joint, in any mix: joint k's position is
``q<k>`` (``q1`` .. ``qN``) or ``q_<joint>`` (``q_elbow_flexion``), likewise ``qd``, ``qdd``,
``tau``, ``u``. A reader takes the arm's joints (``joints``: their names, or their number when
only the numbered form applies; default the paper's three) and maps either form onto the
numbered one (:meth:`Table.column` accepts both). A file without a header line holds exactly
``t, q1..qN``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.columns import (
    PAPER_JOINTS,
    TRIAL_OPTIONAL,
    TRIAL_REQUIRED,
    TRIAL_SIGNALS,
    joint_aliases,
    joint_columns,
    joint_spec,
    trial_columns,
)
from exo_ilc.io.text import (
    MAX_SAMPLES,
    MAX_TABLE_BYTES,
    check_sample_count,
    read_text_table,
    table_text,
)

__all__ = [
    "MAX_TABLE_BYTES",
    "MAX_SAMPLES",
    "check_sample_count",
    "table_text",
    "PAPER_JOINTS",
    "TRIAL_SIGNALS",
    "joint_spec",
    "joint_columns",
    "joint_aliases",
    "Table",
    "read_text_table",
    "read_csv_table",
    "read_opensim",
    "read_reference_file",
    "read_trial_csv",
    "TRIAL_REQUIRED",
    "TRIAL_OPTIONAL",
    "trial_columns",
    "csv_bytes",
]


@dataclass(frozen=True)
class Table:
    """A numeric table read from a text file.

    Attributes
    ----------
    columns : tuple of str
        Column names in file order, as the file spells them.
    data : (N, m) array
        One row per sample.
    first_line : int
        1-based line number of the first data row (sample 0), for messages.
    source : str
        The file name, for messages.
    labels : mapping of str to str
        Numbered column name -> the joint-named column of the file standing for it
        (``q2`` -> ``q_shoulder_flexion``); empty when the file numbers its columns.
    """

    columns: tuple
    data: np.ndarray
    first_line: int
    source: str
    labels: Mapping = field(default_factory=dict, compare=False)

    def label(self, name: str) -> str:
        """The file's name of column ``name`` (numbered or as in the file).

        Parameters
        ----------
        name : str
            Column name.
        """
        return self.labels.get(name, name)

    def index(self, name: str) -> int:
        """The position of column ``name`` (numbered or as in the file) in :attr:`columns`.

        Parameters
        ----------
        name : str
            Column name.
        """
        return self.columns.index(self.label(name))

    def column(self, name: str) -> np.ndarray:
        """The samples of column ``name`` (numbered or as in the file).

        Parameters
        ----------
        name : str
            Column name.
        """
        return self.data[:, self.index(name)]

    def has(self, name: str) -> bool:
        """Whether the table has column ``name`` (numbered or as in the file).

        Parameters
        ----------
        name : str
            Column name.
        """
        return self.label(name) in self.columns

    def line_of(self, sample: int) -> int:
        """1-based line number of sample ``sample`` (0-based).

        Parameters
        ----------
        sample : int
            Sample index (0-based).
        """
        return self.first_line + int(sample)


def _strip_trailing(lines: list) -> list:
    """``lines`` without the blank and ``#`` comment lines at its end."""
    end = len(lines)
    while end and (not lines[end - 1].strip() or lines[end - 1].lstrip().startswith("#")):
        end -= 1
    return lines[:end]


def _is_numbers(fields) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


def _parse_rows(path, lines, first_line: int, columns, split) -> np.ndarray:
    lines = _strip_trailing(lines)
    check_sample_count(path, len(lines))
    m = len(columns)
    rows = []
    for i, line in enumerate(lines):
        fields = split(line)
        if len(fields) != m:
            raise ExoIlcInputError(
                f"{path}: line {first_line + i}: {len(fields)} fields, expected {m} "
                f"({','.join(columns)})" + (" (truncated file?)" if i == len(lines) - 1 else "")
            )
        rows.append(fields)
    if not rows:
        raise ExoIlcInputError(f"{path}: no data rows after the header")
    try:
        return np.array(rows, dtype=float)
    except ValueError:
        pass
    for i, fields in enumerate(rows):  # find the bad cell for the message
        for name, cell in zip(columns, fields, strict=True):
            try:
                float(cell)
            except ValueError:
                raise ExoIlcInputError(
                    f"{path}: line {first_line + i}, column {name}: {cell.strip()!r} is not "
                    "a number"
                ) from None
    raise ExoIlcInputError(f"{path}: cannot read the numbers")  # pragma: no cover


def _check_finite_table(table: Table) -> None:
    bad = ~np.isfinite(table.data)
    if bad.any():
        i, j = (int(x[0]) for x in np.nonzero(bad))
        raise ExoIlcInputError(
            f"{table.source}: line {table.line_of(i)} (sample {i}), column {table.columns[j]}: "
            f"{float(table.data[i, j])!r} is not a finite number"
        )


def _check_ascending(table: Table, name: str = "t") -> None:
    t = table.column(name)
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        i = int(bad[0]) + 1
        raise ExoIlcInputError(
            f"{table.source}: line {table.line_of(i)} (sample {i}), column {name}: time "
            f"{float(t[i])!r} does not increase (previous {float(t[i - 1])!r})"
        )


def _spans(columns) -> str:
    """``t, q1..q7``: the columns with every run of numbered ones shortened."""
    out, i = [], 0
    while i < len(columns):
        m = re.fullmatch(r"(.*?)(\d+)", columns[i])
        j = i
        while m and j + 1 < len(columns) and columns[j + 1] == f"{m[1]}{int(m[2]) + j + 1 - i}":
            j += 1
        out.append(columns[i] if j < i + 2 else f"{columns[i]}..{columns[j]}")
        if j == i + 1:
            out.append(columns[j])
        i = j + 1
    return ", ".join(out)


def _allowed(required, optional, aliases: Mapping) -> str:
    """The columns a header may have, for the message refusing another one."""
    every = [*required, *optional]
    text = ",".join(every) if len(every) <= 16 and not aliases else _spans(every)
    by_name = [alias for alias, num in aliases.items() if num in required]
    if by_name:
        text += f"; or by joint instead of by number: {', '.join(by_name)}"
        if optional:
            text += " and likewise for the other signals"
    return text


def read_csv_table(
    path,
    required,
    optional=(),
    max_bytes: int = MAX_TABLE_BYTES,
    text: str | None = None,
    headerless: bool = False,
    aliases: Mapping | None = None,
) -> Table:
    """Read a comma-separated table with a header line of column names.

    Lines starting with ``#`` before the header are comments, and so are blank and ``#``
    lines after the last data line. Every data line must have one number per column;
    ``nan``/``inf`` are refused with the line and column named, and so is a time column
    ``t`` that does not increase. A UTF-8 byte order mark is accepted; more than
    :data:`MAX_SAMPLES` data lines are refused before they are parsed.

    Parameters
    ----------
    path : path-like
    required : sequence of str
        Columns that must be present.
    optional : sequence of str
        Columns that may be present; any other column is an error.
    max_bytes : int
    text : str, optional
        The file's text when already read (``path`` then only names it).
    headerless : bool
        Also accept a file without a header whose lines hold exactly the ``required``
        columns, in that order (the first line is then numbers, not names).
    aliases : mapping of str to str, optional
        Other names a header may give a column: alias -> the name in ``required`` or
        ``optional`` (:func:`joint_aliases`). Both names of one column is an error.

    Returns
    -------
    Table
        Its :attr:`Table.labels` say which columns the file named by an alias.
    """
    aliases = dict(aliases or {})
    if text is None:
        text = read_text_table(path, max_bytes)
    lines = text.split("\n")[:-1]
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    k = 0
    while k < len(lines) and lines[k].lstrip().startswith("#"):
        k += 1
    if k == len(lines) or (headerless and not _strip_trailing(lines[k:])):
        if headerless:
            raise ExoIlcInputError(f"{path}: no data rows (expected columns {_spans(required)})")
        raise ExoIlcInputError(f"{path}: no header line (expected {','.join(required)})")
    fields = lines[k].split(",")
    if headerless and _is_numbers(fields):
        if len(fields) != len(required):
            raise ExoIlcInputError(
                f"{path}: line {k + 1}: no header line, so expected columns "
                f"{_spans(required)}, got {len(fields)} columns"
            )
        columns = tuple(required)
        data = _parse_rows(path, lines[k:], k + 1, columns, lambda ln: ln.split(","))
        return _checked(Table(columns, data, k + 1, str(path)))
    columns = tuple(c.strip() for c in fields)
    numbered = tuple(aliases.get(c, c) for c in columns)
    allowed = set(required) | set(optional)
    for c, num in zip(columns, numbered, strict=True):
        if num not in allowed:
            raise ExoIlcInputError(
                f"{path}: line {k + 1}: unknown column {c!r} "
                f"(allowed: {_allowed(required, optional, aliases)})"
            )
    for i, num in enumerate(numbered):
        first = numbered.index(num)
        if first != i and columns[first] == columns[i]:
            raise ExoIlcInputError(f"{path}: line {k + 1}: column {columns[i]!r} appears twice")
        if first != i:
            raise ExoIlcInputError(
                f"{path}: line {k + 1}: columns {columns[first]!r} and {columns[i]!r} are the "
                f"same column {num!r}"
            )
    missing = [c for c in required if c not in numbered]
    if missing:
        other = [alias for alias, num in aliases.items() if num == missing[0]]
        raise ExoIlcInputError(
            f"{path}: line {k + 1}: missing column {missing[0]!r}"
            + "".join(f" (or {alias!r})" for alias in other[:1])
            + f" (the header has {','.join(columns)}; required: {_spans(required)})"
        )
    names = {num: c for c, num in zip(columns, numbered, strict=True) if c != num}
    data = _parse_rows(path, lines[k + 1 :], k + 2, columns, lambda ln: ln.split(","))
    return _checked(Table(columns, data, k + 2, str(path), names))


def _checked(table: Table) -> Table:
    _check_finite_table(table)
    if "t" in table.columns:
        _check_ascending(table)
    return table


def read_opensim(path, max_bytes: int = MAX_TABLE_BYTES) -> tuple[Table, bool]:
    """Read an OpenSim motion or storage file (``.mot`` / ``.sto``).

    The header runs to a line ``endheader``; it must state ``inDegrees=yes`` or ``no``
    (exo-ilc does not guess the unit). ``nRows`` / ``nColumns``, when stated, must match the
    data (a mismatch is a truncated or edited file). The next line names the columns
    (tab-separated; runs of spaces are accepted too), the first being ``time``.

    Parameters
    ----------
    path : path-like
    max_bytes : int

    Returns
    -------
    table : Table
        All columns as in the file (the time column renamed ``t``), values unconverted.
    in_degrees : bool
        The header's ``inDegrees``.
    """
    text = read_text_table(path, max_bytes)
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in text.split("\n")[:-1]]
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise ExoIlcInputError(f"{path}: no 'endheader' line (not an OpenSim .mot/.sto)") from None
    header = {}
    for ln in lines[:end]:
        if "=" in ln:
            key, _, value = ln.partition("=")
            header[key.strip().lower()] = value.strip()
    unit = header.get("indegrees", "").lower()
    if unit not in ("yes", "no"):
        raise ExoIlcInputError(
            f"{path}: header must state inDegrees=yes or inDegrees=no (got {unit or 'nothing'!r})"
        )
    if end + 1 >= len(lines):
        raise ExoIlcInputError(f"{path}: no column labels after 'endheader'")

    def split(ln):
        return ln.split("\t") if "\t" in ln else ln.split()

    columns = tuple(c.strip() for c in split(lines[end + 1]))
    if not columns or columns[0].lower() != "time":
        raise ExoIlcInputError(
            f"{path}: line {end + 2}: the first column must be 'time', got {columns[:1]}"
        )
    columns = ("t", *columns[1:])
    dup = sorted({c for c in columns if columns.count(c) > 1})
    if dup:
        raise ExoIlcInputError(f"{path}: line {end + 2}: column {dup[0]!r} appears twice")
    data = _parse_rows(path, lines[end + 2 :], end + 3, columns, split)
    for key, got in (("nrows", data.shape[0]), ("ncolumns", data.shape[1])):
        if key in header:
            try:
                want = int(header[key])
            except ValueError:
                raise ExoIlcInputError(
                    f"{path}: header {key}={header[key]!r} is not a number"
                ) from None
            if want != got:
                raise ExoIlcInputError(
                    f"{path}: header says {key}={want} but the file has {got} (truncated file?)"
                )
    table = Table(columns, data, end + 3, str(path))
    _check_finite_table(table)
    _check_ascending(table)
    return table, unit == "yes"


def _opensim_columns(path, table: Table, columns, joints) -> list[tuple[str, float]]:
    n, names = joint_spec(joints)
    coords = [c for c in table.columns if c != "t"]
    if columns is None:
        named = None if names is None else [f"q_{name}" for name in names]
        for candidate in (joint_columns("q", n), named, names):
            if candidate and all(c in coords for c in candidate):
                return [(c, 1.0) for c in candidate]
        if len(coords) == n:
            return [(c, 1.0) for c in coords]
        listed = f"{', '.join(coords[:8])}{', ...' if len(coords) > 8 else ''}"
        if n == PAPER_JOINTS and names is None:
            order = "the three joints' columns in order q1 (abduction), q2 (flexion), q3 (elbow)"
            example = "-arm_add_r,arm_flex_r,elbow_flex_r"
        else:
            joint_list = ", ".join(names) if names else f"q1..q{n}"
            order = f"the {n} joints' columns in the order of the arm's joints ({joint_list})"
            example = ",".join(["-" + coords[0], *coords[1:n]]) if coords else "-a,b,c"
        raise ExoIlcInputError(
            f"{path}: {len(coords)} coordinate columns ({listed}); name {order}, e.g. "
            f"--columns={example} (a leading '-' flips the sign)"
        )
    if len(columns) != n:
        count = "three" if n == PAPER_JOINTS else str(n)
        raise ExoIlcInputError(
            f"--columns: expected {count} names (one per joint of the arm), got {len(columns)}"
        )
    out = []
    for c in columns:
        sign = -1.0 if c.startswith("-") else 1.0
        name = c[1:] if c[:1] in "+-" else c
        if not name or name[0] in "+-":
            raise ExoIlcInputError(f"--columns: {c!r} is not a column name with one optional sign")
        if name not in coords:
            raise ExoIlcInputError(
                f"{path}: no column {name!r} (has {', '.join(coords[:12])}"
                f"{', ...' if len(coords) > 12 else ''})"
            )
        if any(name == other for other, _ in out):
            raise ExoIlcInputError(f"--columns: column {name!r} is named for two joints")
        out.append((name, sign))
    return out


def read_reference_file(path, columns=None, max_bytes: int = MAX_TABLE_BYTES, joints=None):
    """A reference motion q_d(t) of the arm's joints from a CSV or an OpenSim file.

    * ``.csv``: header ``t`` and one position column per joint, ``q1..qN`` or
      ``q_<joint>`` (s, rad), nothing else; or ``t, q1..qN`` without a header line.
    * ``.mot`` / ``.sto``: OpenSim; ``inDegrees=yes`` converts to rad. Columns are mapped to
      the joints by ``columns`` (N names in the order of q, a leading ``-`` flips the sign);
      default: the columns ``q1..qN`` if present, else ``q_<joint>``, else columns named like
      the arm's joints, else the file's coordinate columns if there are exactly N, else an
      error that lists them.

    Parameters
    ----------
    path : path-like
    columns : sequence of str, optional
        For OpenSim files only: one per joint.
    max_bytes : int
    joints : None, int or sequence of str
        The arm's joints (:func:`joint_spec`); default the paper's three, numbered.

    Returns
    -------
    t : (N,) array
        As in the file (s).
    q : (N, n) array
        rad, one column per joint in the order of q.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    numbered = joint_columns("q", joints)
    if suffix in (".mot", ".sto"):
        table, in_degrees = read_opensim(path, max_bytes)
        mapping = _opensim_columns(path, table, columns, joints)
        q = np.stack([sign * table.column(name) for name, sign in mapping], axis=1)
        if in_degrees:
            q = np.deg2rad(q)
        return table.column("t").copy(), q
    if columns is not None:
        raise ExoIlcInputError(f"{path}: --columns applies to OpenSim .mot/.sto files only")
    if suffix != ".csv":
        raise ExoIlcInputError(f"{path}: a reference is a .csv, .mot or .sto file")
    table = read_csv_table(
        path,
        ("t", *numbered),
        (),
        max_bytes,
        headerless=True,
        aliases=joint_aliases(("q",), joints),
    )
    return table.column("t").copy(), np.stack([table.column(c) for c in numbered], axis=1)


def read_trial_csv(
    path, max_bytes: int = MAX_TABLE_BYTES, text: str | None = None, joints=None
) -> Table:
    """A recorded trial: ``t`` and ``q`` per joint, optionally ``qd, qdd, tau, u`` per joint.

    A joint's column is numbered (``q1..qN``) or named by the joint (``q_<joint>``). A file
    without a header line holds exactly ``t, q1..qN``. Optional signals come in complete
    groups (``qd1..qdN`` or none of them).

    Parameters
    ----------
    path : path-like
    max_bytes : int
    text : str, optional
        The file's text when already read.
    joints : None, int or sequence of str
        The arm's joints (:func:`joint_spec`); default the paper's three, numbered.

    Returns
    -------
    Table
        Time ascending, every value finite; :meth:`Table.column` takes the numbered names.
    """
    required, optional = trial_columns(joints)
    aliases = joint_aliases(("q", *TRIAL_SIGNALS), joints)
    table = read_csv_table(
        path, required, optional, max_bytes, text=text, headerless=True, aliases=aliases
    )
    for prefix in TRIAL_SIGNALS:
        group = joint_columns(prefix, joints)
        missing = [c for c in group if not table.has(c)]
        if missing and len(missing) < len(group):
            alias = next((a for a, num in aliases.items() if num == missing[0]), None)
            raise ExoIlcInputError(
                f"{path}: has some {prefix}* columns but not {missing[0]!r}"
                + (f" (or {alias!r})" if alias else "")
            )
    return table


def csv_bytes(columns, data) -> bytes:
    """A CSV file's bytes: header line, then rows with 17 significant digits (exact floats).

    Parameters
    ----------
    columns : sequence of str
    data : (N, m) array_like

    Returns
    -------
    bytes
    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f"csv_bytes: {len(columns)} columns, data of shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise ValueError("csv_bytes: data contains NaN or Inf")
    buf = [",".join(columns)]
    fmt = ",".join(["%r"] * len(columns))
    buf.extend(fmt % tuple(row) for row in data.tolist())
    return ("\n".join(buf) + "\n").encode()
