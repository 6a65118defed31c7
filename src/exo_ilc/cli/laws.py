"""``exo-ilc laws``: every law of the registry, one line each, with its parameters.

A scenario file's ``[law] type`` takes any of these names, and ``[law.params]`` the listed
parameters (a default ``kp`` / ``kv`` stands for the scenario's feedback gains).
"""

from __future__ import annotations

import math

__all__ = ["add_parser", "describe_law", "laws_text", "run"]


def _value(x) -> str:
    if x is None:
        return "auto"
    if isinstance(x, float):
        return f"{x:g}"
    return str(x)


def _range(param) -> str:
    if getattr(param, "choices", ()):
        return "one of " + ", ".join(param.choices)
    lo, hi = getattr(param, "lo", -math.inf), getattr(param, "hi", math.inf)
    if not isinstance(lo, int | float) or not isinstance(hi, int | float):
        return ""
    if math.isinf(lo) and math.isinf(hi):
        return ""
    left = "(" if getattr(param, "open_lo", False) else "["
    return f"{left}{lo:g}, {hi:g}]"


def describe_law(spec) -> tuple[str, str, list[tuple[str, str, str]]]:
    """Name, one-line summary and ``(parameter, default, range)`` rows of a registered law.

    Reads whatever of these the spec has: ``name``; ``summary`` or ``description``;
    ``params`` (name -> an object with ``default`` and optionally ``lo``, ``hi``,
    ``open_lo``, ``per_joint``, or a plain default) or ``defaults`` (name -> value).

    Parameters
    ----------
    spec : exo_ilc.control.registry.LawSpec
        An entry of :data:`~exo_ilc.control.registry.REGISTRY`.

    Returns
    -------
    name : str
    summary : str
    params : list of (str, str, str)
        Parameter name, its default as text, its range as text (maybe empty, with
        ``", per joint"`` when a list per joint is accepted).
    """
    name = str(getattr(spec, "name", spec))
    summary = next(
        (str(getattr(spec, a)) for a in ("summary", "description") if getattr(spec, a, None)),
        "",
    )
    params = getattr(spec, "params", None)
    if not params:
        params = getattr(spec, "defaults", None) or {}
    rows = []
    for key, p in dict(params).items():
        default = getattr(p, "default", p)
        where = _range(p)
        if getattr(p, "per_joint", False):
            where = f"{where}, per joint" if where else "per joint"
        rows.append((str(key), _value(default), where))
    return name, " ".join(summary.split()), rows


def laws_text(registry=None) -> str:
    """The listing ``exo-ilc laws`` prints.

    Parameters
    ----------
    registry : mapping of str to LawSpec, optional
        Default :data:`exo_ilc.control.registry.REGISTRY`.
    """
    if registry is None:
        from exo_ilc.control.registry import REGISTRY as registry
    lines = [
        "Laws for [law] type, --laws and --law; the parameters [law.params] takes, with their "
        "defaults (kp, kv: the scenario's feedback gains; auto: chosen from the model) and "
        "ranges.",
        "",
    ]
    for spec in registry.values():
        name, summary, rows = describe_law(spec)
        lines.append(f"{name}: {summary}" if summary else name)
        if not rows:
            lines.append("    (no parameters)")
        for key, default, where in rows:
            lines.append(f"    {key} = {default}" + (f"  {where}" if where else ""))
    return "\n".join(lines)


def add_parser(sub) -> None:
    """Register ``laws`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "laws",
        help="list the learning laws: name, one line, parameters with defaults and ranges",
        description="Every law a scenario's [law] type (and --laws, --law) may name, with "
        "the parameters [law.params] takes: default (kp / kv = the feedback gains, auto = "
        "chosen from the model) and allowed range.",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc laws``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (none used).
    """
    print(laws_text())
    return 0
