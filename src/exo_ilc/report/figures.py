"""The paper's figures 6-9 for a learning run (matplotlib, no global backend).

Every function returns a :class:`ReportFigure`, a :class:`matplotlib.figure.Figure` that
IPython shows as a PNG image whether or not pyplot or an inline backend was ever loaded (a
bare ``Figure`` shows only its ``<Figure size ...>`` text there); :func:`save_figure` writes
it as PNG and SVG atomically. Iteration axes carry integer ticks only.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from exo_ilc.io import atomic_write_bytes
from exo_ilc.sim.learning import LearningRun

__all__ = [
    "ReportFigure",
    "integer_ticks",
    "fig6_gains",
    "fig7_max_error",
    "fig8_tracking",
    "fig9_errors",
    "fig_compare",
    "save_figure",
]

_JOINTS = ("q1 shoulder abduction", "q2 shoulder flexion", "q3 elbow flexion")


class ReportFigure(Figure):
    """A matplotlib figure that IPython displays as a PNG image.

    Notes
    -----
    IPython looks for ``_repr_png_`` when no formatter is registered for the figure's type,
    which is the case until pyplot (and with it the inline backend) is imported. A formatter
    that is registered takes precedence, so a figure is never shown twice.
    """

    def set(self, **kwargs):
        """Set several figure properties at once, as matplotlib's ``Artist.set`` does.

        Defined here so that matplotlib does not generate a copy of its docstring for this
        class; the properties are validated by ``Artist.set`` as for any figure.

        Parameters
        ----------
        **kwargs
            Property names and values (``facecolor=...``, ``size_inches=...``).
        """
        return super().set(**kwargs)

    def _repr_png_(self) -> bytes:
        """The figure as PNG bytes (at its own dpi), for IPython's display."""
        buf = io.BytesIO()
        self.savefig(buf, format="png")
        return buf.getvalue()


def integer_ticks(ax) -> None:
    """Put integer ticks only on the x axis of ``ax`` (iterations, trials).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose x axis counts iterations.
    """
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _joint_label(j: int) -> str:
    return _JOINTS[j] if j < len(_JOINTS) else f"q{j + 1}"


def _iterations(run: LearningRun) -> np.ndarray:
    return np.arange(1, run.iterations + 1)


#: The schedule values a law may record (the paper's law does), as Fig. 6 draws them.
_SCHEDULE_LINES = (
    ("M", "C0-", "M_k (rad/s²)"),
    ("M1", "C1--", "M'_k (rad/s²)"),
    ("M2", "C2:", "M''_k (rad/s²)"),
)


def fig6_gains(run: LearningRun) -> Figure:
    """Fig. 6: M_k and |se_k| per iteration, per joint (log scale).

    Parameters
    ----------
    run : LearningRun
        A finished run; M_k, M'_k, M''_k are drawn where its law records them (the paper's
        law does), |se_k| always.
    """
    rec, k = run.records, _iterations(run)
    n = rec["abs_error_sum"].shape[1]
    lines = [line for line in _SCHEDULE_LINES if line[0] in rec]
    fig = ReportFigure(figsize=(7.5, 2.4 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes):
        ax.semilogy(k, rec["abs_error_sum"][:, j], "k-", label="|se_k| (rad s)")
        for key, style, label in lines:
            ax.semilogy(k, rec[key][:, j], style, drawstyle="steps-post", label=label)
        ax.set_ylabel(_joint_label(j))
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small", ncol=2)
    what = "M_k and |se_k|" if lines else "|se_k|"
    axes[0].set_title(f"Fig. 6 - {what} per iteration ({run.plant} plant)")
    axes[-1].set_xlabel("iteration k")
    integer_ticks(axes[-1])
    return fig


def fig7_max_error(run: LearningRun, tolerance: float | None = None) -> Figure:
    """Fig. 7: max |e_i| per iteration per joint, log scale, with the tolerance.

    Parameters
    ----------
    run : LearningRun
        A finished learning run.
    tolerance : float, optional
        Tolerance line (rad); none drawn when None.
    """
    err, k = run.records["max_abs_error"], _iterations(run)
    fig = ReportFigure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for j in range(err.shape[1]):
        ax.semilogy(k, err[:, j], marker=".", ms=3, label=_joint_label(j))
    if tolerance is not None:
        ax.axhline(tolerance, color="k", ls="--", lw=1, label=f"tolerance {tolerance:g} rad")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("max |e_i| over the trial (rad)")
    ax.set_title(f"Fig. 7 - maximum error per iteration ({run.plant} plant)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    integer_ticks(ax)
    return fig


def _last(run: LearningRun):
    k = max(run.trials)
    return k, run.trials[k]


def fig8_tracking(run: LearningRun) -> Figure:
    """Fig. 8: q_d (solid) and q (dashed) after the last iteration.

    Parameters
    ----------
    run : LearningRun
        A finished learning run.
    """
    k, data = _last(run)
    fig = ReportFigure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for j in range(data.n):
        ax.plot(data.t, data.q_ref[:, j], f"C{j}-", label=f"q_d{j + 1}")
        ax.plot(data.t, data.q[:, j], f"C{j}--", label=f"q_{j + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("joint angle (rad)")
    ax.set_title(f"Fig. 8 - tracking after iteration {k} ({run.plant} plant)")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=3)
    return fig


def fig9_errors(run: LearningRun) -> Figure:
    """Fig. 9: tracking errors e_i(t) after the last iteration.

    Parameters
    ----------
    run : LearningRun
        A finished learning run.
    """
    k, data = _last(run)
    fig = ReportFigure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for j in range(data.n):
        ax.plot(data.t, data.e[:, j], f"C{j}-", label=f"e_{j + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("e_i(t) = q_di - q_i (rad)")
    ax.set_title(f"Fig. 9 - tracking errors after iteration {k} ({run.plant} plant)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def save_figure(fig: Figure, stem: str | Path, formats=("png", "svg")) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.svg`` (atomically); returns the paths.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    stem : str or Path
        Output path without suffix.
    formats : sequence of str
        File formats (suffixes) to write.
    """
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        meta = {"Date": None} if fmt == "svg" else {}
        fig.savefig(buf, format=fmt, dpi=120, metadata=meta)
        path = Path(f"{stem}.{fmt}")
        atomic_write_bytes(path, buf.getvalue())
        out.append(path)
    return out


def fig_compare(runs: dict, scenario: str, tolerance: float | None = None) -> Figure:
    """Max error (worst joint) per iteration of every law on one scenario, log scale.

    Parameters
    ----------
    runs : dict of law name to LearningRun
    scenario : str
    tolerance : float, optional
    """
    fig = ReportFigure(figsize=(8.5, 4.8), layout="constrained")
    ax = fig.subplots()
    styles = ["-", "--", ":", "-."]
    for i, (law, run) in enumerate(runs.items()):
        if not run.iterations:
            continue
        err = run.records["max_abs_error"].max(axis=1)
        label = law + (" (stopped)" if run.stopped else "")
        ax.semilogy(_iterations(run), err, styles[i // 10 % 4], color=f"C{i % 10}", label=label)
    if tolerance is not None:
        ax.axhline(tolerance, color="k", lw=1, ls="--")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("max over joints of max |e_i| (rad)")
    ax.set_title(f"Laws compared - scenario {scenario}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2)
    integer_ticks(ax)
    return fig
