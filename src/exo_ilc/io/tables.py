"""exo-ilc's table formats: CSV and OpenSim .mot/.sto, the one reader of references and trials.

Readers are strict: every problem is one :class:`~exo_ilc.errors.ExoIlcInputError` line naming
the file, the line or sample and the column. Nothing here knows about sessions, joints' limits
or references' derivatives.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "MAX_TABLE_BYTES",
    "MAX_SAMPLES",
    "check_sample_count",
    "table_text",
    "Table",
    "read_text_table",
    "read_csv_table",
    "read_opensim",
    "read_reference_file",
    "read_trial_csv",
    "TRIAL_REQUIRED",
    "TRIAL_OPTIONAL",
    "csv_bytes",
]

#: Largest table file read (bytes): a 10-minute trial at 1 kHz with every optional column is
#: about 60 MB of text; anything larger is refused before it is read.
MAX_TABLE_BYTES = 128 * 1024 * 1024

#: Most samples a table (reference or trial) may hold: 16 minutes at 1 kHz. Checked before
#: any array of that size is allocated (:func:`check_sample_count`).
MAX_SAMPLES = 10**6

#: Columns a trial CSV must have, and the optional ones (n = 3 joints).
TRIAL_REQUIRED = ("t", "q1", "q2", "q3")
TRIAL_OPTIONAL = tuple(f"{p}{j}" for p in ("qd", "qdd", "tau", "u") for j in (1, 2, 3))


@dataclass(frozen=True)
class Table:
    """A numeric table read from a text file.

    Attributes
    ----------
    columns : tuple of str
        Column names in file order.
    data : (N, m) array
        One row per sample.
    first_line : int
        1-based line number of the first data row (sample 0), for messages.
    source : str
        The file name, for messages.
    """

    columns: tuple
    data: np.ndarray
    first_line: int
    source: str

    def column(self, name: str) -> np.ndarray:
        """The samples of column ``name``.

        Parameters
        ----------
        name : str
            Column name.
        """
        return self.data[:, self.columns.index(name)]

    def has(self, name: str) -> bool:
        """Whether the table has column ``name``.

        Parameters
        ----------
        name : str
            Column name.
        """
        return name in self.columns

    def line_of(self, sample: int) -> int:
        """1-based line number of sample ``sample`` (0-based).

        Parameters
        ----------
        sample : int
            Sample index (0-based).
        """
        return self.first_line + int(sample)


def _read_limited(path, max_bytes: int) -> bytes:
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ExoIlcInputError(f"{path}: file not found") from None
    except OSError as exc:
        raise ExoIlcInputError(f"{path}: cannot read it: {exc.strerror}") from None
    if not path.is_file():
        raise ExoIlcInputError(f"{path}: not a regular file")
    if size > max_bytes:
        raise ExoIlcInputError(f"{path}: {size} bytes is over the size limit of {max_bytes} bytes")
    with open(path, "rb") as fh:
        raw = fh.read(max_bytes + 1)
    if len(raw) > max_bytes:  # grew while we read it
        raise ExoIlcInputError(f"{path}: over the size limit of {max_bytes} bytes")
    return raw


def check_sample_count(where, samples: int) -> None:
    """Refuse more than :data:`MAX_SAMPLES` samples, before anything that large is allocated.

    Parameters
    ----------
    where : str or path-like
        What to name in the message (a file, ``--dt``).
    samples : int or float
        The number of samples asked for (a float such as T / dt + 1 is accepted).

    Raises
    ------
    ExoIlcInputError
        Over the limit.
    """
    if not samples <= MAX_SAMPLES:
        raise ExoIlcInputError(
            f"{where}: {float(samples):.4g} samples, over the limit of {MAX_SAMPLES:.0e} "
            "(a longer sample time or a shorter motion)"
        )


def table_text(path, raw: bytes) -> str:
    """The text of a table file's bytes, refusing what is not a complete text file.

    A UTF-8 byte order mark (what spreadsheets write) is dropped.

    Parameters
    ----------
    path : path-like
        The file, for messages.
    raw : bytes
        Its content.

    Returns
    -------
    str

    Raises
    ------
    ExoIlcInputError
        Empty, binary (NUL, non-UTF-8, control characters), or truncated (the last line lacks
        its newline).
    """
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    if not raw:
        raise ExoIlcInputError(f"{path}: empty file")
    nul = raw.find(b"\0")
    if nul >= 0:
        raise ExoIlcInputError(f"{path}: binary data (NUL byte at offset {nul}), not a text table")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ExoIlcInputError(
            f"{path}: binary data (not UTF-8 text at offset {exc.start}), not a text table"
        ) from None
    bad = re.search(r"[\x01-\x08\x0b\x0c\x0e-\x1f\x7f]", text)
    if bad:
        raise ExoIlcInputError(
            f"{path}: binary data (control character {bad.group()!r} at offset {bad.start()})"
        )
    if not text.endswith("\n"):
        raise ExoIlcInputError(
            f"{path}: the last line does not end with a newline (truncated file?)"
        )
    return text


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


def read_text_table(path, max_bytes: int = MAX_TABLE_BYTES) -> str:
    """The text of a table file, refusing what is not a complete text file.

    Parameters
    ----------
    path : path-like
    max_bytes : int
        Size limit; larger files are refused before they are read.

    Returns
    -------
    str
        As :func:`table_text` gives it.

    Raises
    ------
    ExoIlcInputError
        Missing, over the size limit, or what :func:`table_text` refuses.
    """
    return table_text(path, _read_limited(path, max_bytes))


def read_csv_table(
    path,
    required,
    optional=(),
    max_bytes: int = MAX_TABLE_BYTES,
    text: str | None = None,
    headerless: bool = False,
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

    Returns
    -------
    Table
    """
    if text is None:
        text = read_text_table(path, max_bytes)
    lines = text.split("\n")[:-1]
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    k = 0
    while k < len(lines) and lines[k].lstrip().startswith("#"):
        k += 1
    if k == len(lines):
        raise ExoIlcInputError(f"{path}: no header line (expected {','.join(required)})")
    fields = lines[k].split(",")
    if headerless and _is_numbers(fields):
        if len(fields) != len(required):
            raise ExoIlcInputError(
                f"{path}: line {k + 1}: {len(fields)} numbers and no header line; a file "
                f"without a header has exactly the columns {','.join(required)}"
            )
        columns = tuple(required)
        data = _parse_rows(path, lines[k:], k + 1, columns, lambda ln: ln.split(","))
        return _checked(Table(columns, data, k + 1, str(path)))
    columns = tuple(c.strip() for c in fields)
    allowed = set(required) | set(optional)
    for c in columns:
        if c not in allowed:
            known = ",".join([*required, *optional])
            raise ExoIlcInputError(f"{path}: line {k + 1}: unknown column {c!r} (allowed: {known})")
    dup = sorted({c for c in columns if columns.count(c) > 1})
    if dup:
        raise ExoIlcInputError(f"{path}: line {k + 1}: column {dup[0]!r} appears twice")
    missing = [c for c in required if c not in columns]
    if missing:
        raise ExoIlcInputError(
            f"{path}: line {k + 1}: missing column {missing[0]!r} (the header has "
            f"{','.join(columns)}; required: {','.join(required)})"
        )
    data = _parse_rows(path, lines[k + 1 :], k + 2, columns, lambda ln: ln.split(","))
    return _checked(Table(columns, data, k + 2, str(path)))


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


def _opensim_columns(path, table: Table, columns) -> list[tuple[str, float]]:
    names = [c for c in table.columns if c != "t"]
    if columns is None:
        if all(f"q{j}" in names for j in (1, 2, 3)):
            return [("q1", 1.0), ("q2", 1.0), ("q3", 1.0)]
        if len(names) == 3:
            return [(c, 1.0) for c in names]
        raise ExoIlcInputError(
            f"{path}: {len(names)} coordinate columns ({', '.join(names[:8])}"
            f"{', ...' if len(names) > 8 else ''}); name the three joints' columns in order "
            "q1 (abduction), q2 (flexion), q3 (elbow), e.g. --columns=-arm_add_r,arm_flex_r,"
            "elbow_flex_r (a leading '-' flips the sign)"
        )
    out = []
    for c in columns:
        sign = -1.0 if c.startswith("-") else 1.0
        name = c[1:] if c[:1] in "+-" else c
        if not name or name[0] in "+-":
            raise ExoIlcInputError(f"--columns: {c!r} is not a column name with one optional sign")
        if name not in names:
            raise ExoIlcInputError(
                f"{path}: no column {name!r} (has {', '.join(names[:12])}"
                f"{', ...' if len(names) > 12 else ''})"
            )
        if any(name == other for other, _ in out):
            raise ExoIlcInputError(f"--columns: column {name!r} is named for two joints")
        out.append((name, sign))
    return out


def read_reference_file(path, columns=None, max_bytes: int = MAX_TABLE_BYTES):
    """A reference motion q_d(t) of three joints from a CSV or an OpenSim file.

    * ``.csv``: header ``t,q1,q2,q3`` (s, rad), nothing else; or the same four columns
      without a header line.
    * ``.mot`` / ``.sto``: OpenSim; ``inDegrees=yes`` converts to rad. Columns are mapped to
      the joints by ``columns`` (three names in the order q1, q2, q3, a leading ``-`` flips
      the sign); default: columns named ``q1, q2, q3`` if present, else the file's coordinate
      columns if there are exactly three, else an error that lists them.

    Parameters
    ----------
    path : path-like
    columns : sequence of three str, optional
        For OpenSim files only.
    max_bytes : int

    Returns
    -------
    t : (N,) array
        As in the file (s).
    q : (N, 3) array
        rad.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".mot", ".sto"):
        table, in_degrees = read_opensim(path, max_bytes)
        if columns is not None and len(columns) != 3:
            raise ExoIlcInputError(f"--columns: expected three names, got {len(columns)}")
        mapping = _opensim_columns(path, table, columns)
        q = np.stack([sign * table.column(name) for name, sign in mapping], axis=1)
        if in_degrees:
            q = np.deg2rad(q)
        return table.column("t").copy(), q
    if columns is not None:
        raise ExoIlcInputError(f"{path}: --columns applies to OpenSim .mot/.sto files only")
    if suffix != ".csv":
        raise ExoIlcInputError(f"{path}: a reference is a .csv, .mot or .sto file")
    table = read_csv_table(path, ("t", "q1", "q2", "q3"), (), max_bytes, headerless=True)
    return table.column("t").copy(), table.data[:, 1:4].copy()


def read_trial_csv(path, max_bytes: int = MAX_TABLE_BYTES, text: str | None = None) -> Table:
    """A recorded trial: columns ``t,q1,q2,q3`` and optionally ``qd*, qdd*, tau*, u*``.

    A file without a header line holds exactly ``t,q1,q2,q3``.

    Optional signals come in complete groups (``qd1,qd2,qd3`` or none of them).

    Parameters
    ----------
    path : path-like
    max_bytes : int
    text : str, optional
        The file's text when already read.

    Returns
    -------
    Table
        Time ascending, every value finite.
    """
    table = read_csv_table(
        path, TRIAL_REQUIRED, TRIAL_OPTIONAL, max_bytes, text=text, headerless=True
    )
    for prefix in ("qd", "qdd", "tau", "u"):
        have = [table.has(f"{prefix}{j}") for j in (1, 2, 3)]
        if any(have) and not all(have):
            missing = next(f"{prefix}{j}" for j in (1, 2, 3) if not table.has(f"{prefix}{j}"))
            raise ExoIlcInputError(f"{path}: has some {prefix}* columns but not {missing!r}")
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
