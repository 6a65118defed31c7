"""Table files as text: size limits, and the checks that a file is a complete text file.

Every problem is one :class:`~exo_ilc.errors.ExoIlcInputError` line naming the file.
"""

from __future__ import annotations

import re
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError

__all__ = ["MAX_TABLE_BYTES", "MAX_SAMPLES", "check_sample_count", "table_text", "read_text_table"]

#: Largest table file read (bytes): a 10-minute trial at 1 kHz with every optional column is
#: about 60 MB of text; anything larger is refused before it is read.
MAX_TABLE_BYTES = 128 * 1024 * 1024

#: Most samples a table (reference or trial) may hold: 16 minutes at 1 kHz. Checked before
#: any array of that size is allocated (:func:`check_sample_count`).
MAX_SAMPLES = 10**6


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


#: The control characters a text table may not hold (tab, newline and return it may).
_CONTROL = r"[\x01-\x08\x0b\x0c\x0e-\x1f\x7f]"
_TEXT_BYTES = bytes(b for b in range(256) if not re.fullmatch(_CONTROL.encode(), bytes([b])))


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
    # Bytes first (one pass of bytes.translate, ~100 times faster than the search); the
    # control characters are single bytes that no other UTF-8 character's bytes contain.
    bad = raw.translate(None, _TEXT_BYTES) and re.search(_CONTROL, text)
    if bad:
        raise ExoIlcInputError(
            f"{path}: binary data (control character {bad.group()!r} at offset {bad.start()})"
        )
    if not text.endswith("\n"):
        raise ExoIlcInputError(
            f"{path}: the last line does not end with a newline (truncated file?)"
        )
    return text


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
