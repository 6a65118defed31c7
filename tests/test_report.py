"""Report figures: shown as PNG images by IPython, integer ticks on iteration axes."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from IPython.core.formatters import DisplayFormatter

import exo_ilc
from exo_ilc.report.figures import (
    fig6_gains,
    fig7_max_error,
    fig8_tracking,
    fig9_errors,
    fig_compare,
)

ITERATIONS = 3


@pytest.fixture(scope="module")
def run():
    """Three iterations of the paper's law on the linearized plant, a 0.5 s motion at 5 ms."""
    scenario = exo_ilc.load_scenario()
    ref = exo_ilc.Reference.quintic([0.3, 0.2, 0.1], duration=0.5, dt=0.005)
    plant = exo_ilc.LinearizedPlant(3, scenario.disturbance())
    return exo_ilc.run_learning(plant, scenario.paper_law(), scenario.feedback(), ref, ITERATIONS)


def _figures(run):
    return {
        "fig6": fig6_gains(run),
        "fig7": fig7_max_error(run, 1e-3),
        "fig8": fig8_tracking(run),
        "fig9": fig9_errors(run),
        "compare": fig_compare({"sgn_pdd2": run}, "short", 1e-3),
    }


def test_figures_display_as_png_without_pyplot(run):
    formatter = DisplayFormatter()
    for name, fig in _figures(run).items():
        data, _ = formatter.format(fig)
        assert "image/png" in data, name
        assert data["image/png"][:8] == b"\x89PNG\r\n\x1a\n", name


def test_iteration_axes_have_integer_ticks_only(run):
    figures = _figures(run)
    for name in ("fig6", "fig7", "compare"):
        fig = figures[name]
        fig.savefig(io.BytesIO(), format="png")  # lay out and place the ticks
        ax = fig.axes[-1]
        ticks = ax.get_xticks()
        lo, hi = ax.get_xlim()
        shown = ticks[(ticks >= lo) & (ticks <= hi)]
        assert shown.size >= 2, name
        assert np.all(shown == np.round(shown)), f"{name}: fractional iteration ticks {shown}"


def test_fig6_shows_the_schedule_values_only_of_a_law_that_records_them(run):
    scenario = exo_ilc.load_scenario()
    ref = exo_ilc.Reference.quintic([0.3, 0.2, 0.1], duration=0.5, dt=0.005)
    plant = exo_ilc.LinearizedPlant(3, scenario.disturbance())
    ctx = exo_ilc.LawContext(scenario.feedback(), ref.dt, len(ref.t))
    law, fb = exo_ilc.make_law("pd_type", ctx)
    other = exo_ilc.run_learning(plant, law, fb, ref, ITERATIONS)

    def legend(r):
        return [t.get_text() for t in fig6_gains(r).axes[0].get_legend().get_texts()]

    assert legend(run) == ["|se_k| (rad s)", "M_k (rad/s²)", "M'_k (rad/s²)", "M''_k (rad/s²)"]
    assert legend(other) == ["|se_k| (rad s)"]
    assert {"M", "M1", "M2"} <= set(run.records) and not {"M", "M1", "M2"} & set(other.records)
    # the records are the update's own schedule values, iteration by iteration
    np.testing.assert_array_equal(run.records["M"][0], [0.001, 0.001, 0.001])


def test_run_json_writes_a_schedules_hole_as_null():
    from exo_ilc.report.metrics import run_json

    doc = json.loads(run_json({"law": {"M1": {"values": [0.01, float("nan")]}}}, {}))
    assert doc["config"]["law"]["M1"]["values"] == [0.01, None]
