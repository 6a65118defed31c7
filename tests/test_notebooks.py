"""The notebooks execute, and every cell that makes a figure shows it as a PNG image.

Each notebook runs in a fresh kernel (nbclient, the ``python3`` kernel of this interpreter)
whose working directory and ``TMPDIR`` are a temporary folder, so nothing is written into the
repository; with ``EXO_ILC_EXECUTED_NOTEBOOKS`` set (``make test`` sets it to ``build/notebooks``)
the executed notebook is also saved there, for the docs site to reuse (``tools/docs_site.py``).
A cell that makes a figure carries the tag ``figure`` in its metadata; after
execution a cell has an ``image/png`` output exactly when it carries the tag, and no output
shows a figure only as its ``<Figure size ...>`` text (what a bare matplotlib figure gives
when no inline backend was loaded).
"""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = REPO / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
FIGURE_TAG = "figure"
CELL_TIMEOUT_S = 300


def _text(value) -> str:
    return value if isinstance(value, str) else "".join(value)


def _label(index: int, cell) -> str:
    first = _text(cell.source).strip().splitlines()
    return f"cell {index} ({first[0][:60] if first else 'empty'!r})"


def figure_problems(nb) -> list[str]:
    """What is wrong with the figures of an executed notebook (empty when nothing is).

    Parameters
    ----------
    nb : nbformat.NotebookNode
        An executed notebook.
    """
    problems = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        tagged = FIGURE_TAG in cell.metadata.get("tags", [])
        bundles = [out.get("data", {}) for out in cell.get("outputs", [])]
        images = [b for b in bundles if "image/png" in b]
        for bundle in bundles:
            if "image/png" not in bundle and _text(bundle.get("text/plain", "")).startswith(
                "<Figure"
            ):
                problems.append(f"{_label(index, cell)}: a figure shown only as text")
        if tagged and not images:
            problems.append(f"{_label(index, cell)}: tagged {FIGURE_TAG!r} but shows no image")
        if images and not tagged:
            problems.append(f"{_label(index, cell)}: shows an image but is not tagged")
    return problems


def test_every_notebook_is_found():
    assert len(NOTEBOOKS) >= 9, NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
@pytest.mark.notebook
def test_notebook_executes_and_shows_its_figures(path, tmp_path, monkeypatch):
    before = sorted(p.name for p in NOTEBOOK_DIR.iterdir())
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the kernel's tempfile folders land here
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()
    problems = figure_problems(nb)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)
    assert sorted(p.name for p in NOTEBOOK_DIR.iterdir()) == before, "files written into notebooks/"
    saved = os.environ.get("EXO_ILC_EXECUTED_NOTEBOOKS")
    if saved:  # what the docs site shows: written whole, then renamed
        Path(saved).mkdir(parents=True, exist_ok=True)
        partial = Path(saved) / f"{path.stem}.partial"
        nbformat.write(nb, partial)
        partial.replace(Path(saved) / path.name)
