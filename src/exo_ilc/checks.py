"""The one validator: TOML keys of a scenario, law parameters, CLI arguments, JSON documents.

Every check takes the value read from a file and the key path to name in an error, and returns
the value (converted where a conversion is part of the rule). A bad value raises
:class:`~exo_ilc.errors.ExoIlcInputError` with one line naming the key: wrong type, not finite,
out of range, wrong length. The scenario schema (:mod:`exo_ilc.config.scenario`) and the law
registry's :class:`~exo_ilc.control.registry.Param` are both built from these.
"""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Callable, Mapping

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "where",
    "shown",
    "to_float",
    "check_number",
    "number",
    "vector",
    "choice",
    "string",
    "boolean",
    "optional_vector",
    "per_segment",
    "validate",
    "merge",
    "check_names",
    "from_text",
    "optional",
    "matching",
    "instance",
]

Check = Callable[[object, tuple], object]


def where(path: tuple[str, ...]) -> str:
    """A key path as written in an error (``"run.dt"``).

    Parameters
    ----------
    path : tuple of str
        The keys from the top of the file.
    """
    return ".".join(path)


def shown(value) -> str:
    """A value for a one-line message: its repr, or its size when the repr is long.

    Parameters
    ----------
    value : object

    Examples
    --------
    >>> shown(10**400)
    'an integer of 401 digits'
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        digits = len(str(abs(int(value))))
        if digits > 20:
            return f"an integer of {digits} digits"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _named(name: str, text: str) -> str:
    """``"name: text"``, or ``text`` alone when ``name`` is empty (argparse names the option)."""
    return f"{name}: {text}" if name else text


def _bound(x) -> str:
    """A range's end as written: an integer exactly, a float with ``%g``."""
    return str(x) if isinstance(x, numbers.Integral) else f"{x:g}"


def to_float(value, name: str) -> float:
    """One number as a Python float (NaN and infinities pass), else one line naming it.

    Parameters
    ----------
    value : object
        Ints, floats and NumPy scalars are numbers; bools and strings are not.
    name : str
        The key or parameter named in an error.

    Returns
    -------
    float
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ExoIlcInputError(_named(name, f"expected a number, got {shown(value)}"))
    try:
        return float(value)
    except OverflowError:  # an integer beyond the floats' range
        raise ExoIlcInputError(_named(name, f"{shown(value)} is too large for a float")) from None


def check_number(
    value,
    name: str,
    lo: float = -math.inf,
    hi: float = math.inf,
    integer: bool = False,
    open_lo: bool = False,
    open_hi: bool = False,
    as_typed: str | None = None,
):
    """``value`` if it is a finite number in the range, else one line naming ``name``.

    The one numeric check: scenario keys (:func:`number`), law parameters
    (:class:`~exo_ilc.control.registry.Param`) and the laws' own arguments
    (:func:`exo_ilc.control.base.as_number`) all come here.

    Parameters
    ----------
    value : object
        As read from TOML or given in Python (booleans are not numbers).
    name : str
        The key named in an error.
    lo, hi : float
        The allowed range (closed unless ``open_lo`` / ``open_hi``).
    integer : bool
        Whether only integers are allowed.
    open_lo, open_hi : bool
        Whether ``lo`` / ``hi`` themselves are excluded.
    as_typed : str, optional
        The value as the user typed it (a command-line argument), shown in an error.

    Returns
    -------
    int or float
        ``value`` unchanged (a NumPy scalar as the Python number it holds).

    Examples
    --------
    >>> check_number(10**400, "gp", 0.0, 1e6)
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: gp: an integer of 401 digits is too large for a float
    """
    as_float = to_float(value, name)
    if isinstance(value, np.generic):
        value = value.item()
    text = shown(value) if as_typed is None else as_typed
    if integer and not isinstance(value, numbers.Integral):
        raise ExoIlcInputError(_named(name, f"expected an integer, got {text}"))
    if not math.isfinite(as_float):
        raise ExoIlcInputError(_named(name, f"{text} is not finite"))
    outside = as_float < lo or as_float > hi
    if outside or (open_lo and as_float == lo) or (open_hi and as_float == hi):
        rng = f"{'(' if open_lo else '['}{_bound(lo)}, {_bound(hi)}{')' if open_hi else ']'}"
        raise ExoIlcInputError(_named(name, f"{text} is outside {rng}"))
    return value


def from_text(text: str, integer: bool = False, name: str = ""):
    """The number a command-line argument spells (to check with :func:`check_number`).

    Parameters
    ----------
    text : str
        The argument as typed.
    integer : bool
        Whether it must spell an integer (``"3.0"`` does not).
    name : str
        The option named in an error (empty: argparse names it).

    Returns
    -------
    int or float

    Examples
    --------
    >>> from_text("http", integer=True)
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: expected an integer, got 'http'
    """
    try:
        return int(text) if integer else float(text)
    except ValueError:
        what = "an integer" if integer else "a number"
        raise ExoIlcInputError(_named(name, f"expected {what}, got {text!r}")) from None


def number(lo=-math.inf, hi=math.inf, integer=False, open_lo=False) -> Check:
    """A check of one number in a range (see :func:`check_number`).

    Parameters
    ----------
    lo, hi : float
        The allowed range.
    integer : bool
        Whether only integers are allowed.
    open_lo : bool
        Whether ``lo`` itself is excluded.
    """

    def check(value, path):
        return check_number(value, where(path), lo, hi, integer, open_lo)

    return check


def _item_path(path: tuple, i: int) -> tuple:
    return (*path[:-1], f"{path[-1]}[{i}]")


def vector(length=None, lo=-math.inf, hi=math.inf, allow_nan=False, integer=False, minlen=1):
    """A check of a list of numbers in a range.

    Parameters
    ----------
    length : int, optional
        The exact number of entries.
    lo, hi : float
        The range of each entry.
    allow_nan : bool
        Whether NaN entries are allowed (a schedule's "not set").
    integer : bool
        Whether only integers are allowed.
    minlen : int
        The fewest entries.
    """
    item = number(lo, hi, integer=integer)

    def check(value, path):
        if not isinstance(value, list):
            raise ExoIlcInputError(f"{where(path)}: expected a list, got {value!r}")
        if length is not None and len(value) != length:
            raise ExoIlcInputError(f"{where(path)}: expected {length} entries, got {len(value)}")
        if len(value) < minlen:
            raise ExoIlcInputError(
                f"{where(path)}: expected at least {minlen} "
                f"{'entry' if minlen == 1 else 'entries'}, got {len(value)}"
            )
        out = []
        for i, v in enumerate(value):
            if allow_nan and isinstance(v, float) and math.isnan(v):
                out.append(v)
            else:
                out.append(item(v, _item_path(path, i)))
        return out

    return check


def choice(*options) -> Check:
    """A check that the value is one of ``options``.

    Parameters
    ----------
    *options
        The allowed values.
    """

    def check(value, path):
        if value not in options:
            raise ExoIlcInputError(f"{where(path)}: {value!r} is not one of {list(options)}")
        return value

    return check


def string(value, path):
    """Check that ``value`` is a string.

    Parameters
    ----------
    value : object
    path : tuple of str
    """
    if not isinstance(value, str):
        raise ExoIlcInputError(f"{where(path)}: expected a string, got {value!r}")
    return value


def boolean(value, path):
    """Check that ``value`` is true or false.

    Parameters
    ----------
    value : object
    path : tuple of str
    """
    if not isinstance(value, bool):
        raise ExoIlcInputError(f"{where(path)}: expected true or false, got {value!r}")
    return value


def optional_vector(length, lo, hi, open_lo=False) -> Check:
    """A check of an empty list (not set) or ``length`` numbers in the range.

    Parameters
    ----------
    length : int
    lo, hi : float
    open_lo : bool
    """
    item = number(lo, hi, open_lo=open_lo)

    def check(value, path):
        if not isinstance(value, list) or len(value) not in (0, length):
            raise ExoIlcInputError(f"{where(path)}: expected [] or {length} numbers, got {value!r}")
        return [item(v, _item_path(path, i)) for i, v in enumerate(value)]

    return check


def per_segment(lo, hi, segments: int = 2) -> Check:
    """A check of one number, or one number per segment (upper arm, forearm + hand).

    Parameters
    ----------
    lo, hi : float
    segments : int
    """
    one = number(lo, hi)
    each = vector(segments, lo, hi)

    def check(value, path):
        return each(value, path) if isinstance(value, list) else one(value, path)

    return check


def validate(data, schema: Mapping, path: tuple, source: str) -> dict:
    """``data`` checked against ``schema`` (nested tables of checks).

    Parameters
    ----------
    data : dict
        As read from TOML.
    schema : mapping
        Key -> check, or key -> nested schema.
    path : tuple of str
        Where ``data`` sits in the file.
    source : str
        The file (or option) named first in an error.

    Returns
    -------
    dict
        The checked values.
    """
    if not isinstance(data, dict):
        raise ExoIlcInputError(f"{source}: [{where(path)}] must be a table")
    out = {}
    for key, value in data.items():
        if key not in schema:
            known = ", ".join(sorted(schema))
            raise ExoIlcInputError(
                f"{source}: unknown key {where((*path, key))!r} (known here: {known})"
            )
        check = schema[key]
        if isinstance(check, dict):
            out[key] = validate(value, check, (*path, key), source)
        else:
            try:
                out[key] = check(value, (*path, key))
            except ExoIlcInputError as exc:
                raise ExoIlcInputError(f"{source}: {exc}") from None
    return out


def merge(base: dict, override: dict) -> dict:
    """A copy of ``base`` with ``override`` applied key by key (tables merged).

    Parameters
    ----------
    base, override : dict

    Returns
    -------
    dict

    Examples
    --------
    >>> merge({"run": {"dt": 1, "seed": 0}}, {"run": {"seed": 3}})
    {'run': {'dt': 1, 'seed': 3}}
    """
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def check_names(names, allowed, what: str) -> tuple[str, ...]:
    """``names`` if each is one of ``allowed`` and none is repeated.

    Parameters
    ----------
    names : iterable of str
        E.g. the laws of ``--laws``.
    allowed : iterable of str
        The known names.
    what : str
        What they are, named in an error ("law", "scenario").

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> check_names(["a", "a"], ["a", "b"], "law")
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: law 'a' is named twice
    """
    allowed = tuple(allowed)
    out: list[str] = []
    for name in names:
        if name not in allowed:
            raise ExoIlcInputError(f"unknown {what} {name!r} (one of {', '.join(allowed)})")
        if name in out:
            raise ExoIlcInputError(f"{what} {name!r} is named twice")
        out.append(name)
    if not out:
        raise ExoIlcInputError(f"no {what} named")
    return tuple(out)


def optional(check: Check) -> Check:
    """A check that lets None (JSON's ``null``) through and checks anything else.

    Parameters
    ----------
    check : callable
        ``check(value, path)`` of the value when it is set.
    """

    def check_optional(value, path):
        return None if value is None else check(value, path)

    return check_optional


def matching(pattern, what: str) -> Check:
    """A check of a string that matches ``pattern`` whole (a sha256, a file name).

    Parameters
    ----------
    pattern : re.Pattern
        Anchored regular expression.
    what : str
        What a match is, named in an error ("a sha256").
    """

    def check(value, path):
        if not (isinstance(value, str) and pattern.match(value)):
            raise ExoIlcInputError(f"{where(path)}: expected {what}, got {shown(value)}")
        return value

    return check


def instance(kind: type, what: str) -> Check:
    """A check that the value is a ``kind`` (a JSON list or object).

    Parameters
    ----------
    kind : type
        E.g. ``list`` or ``dict``.
    what : str
        Named in an error ("a list", "an object").
    """

    def check(value, path):
        if not isinstance(value, kind):
            raise ExoIlcInputError(f"{where(path)}: expected {what}, got {shown(value)}")
        return value

    return check
