"""Assemble the docs site's sources for ``mkdocs build`` (``make docs``).

``python tools/docs_site.py`` writes ``build/docs-src/`` (``mkdocs.yml``'s ``docs_dir``):

* ``index.md``: the README, its links rewritten for the site;
* every page, figure and table of ``docs/``, ``benchmarks.md`` and ``changelog.md``;
* ``notebooks/*.ipynb``: the notebooks *executed*, with their outputs and figures. An executed
  copy in ``build/notebooks/`` is reused when it is newer than its notebook and than every
  file of ``src/`` (``make test`` leaves such copies: the notebook tests save what they
  executed when ``EXO_ILC_EXECUTED_NOTEBOOKS`` names that folder); the others are executed
  here, each in a fresh kernel in a temporary folder, as the tests do;
* ``api/*.md``: the API reference, one page per subpackage, rendered by mkdocstrings from
  the numpydoc docstrings.

Nothing is written outside ``build/``. ``python tools/docs_site.py check`` checks the built
site: no page loads anything from another host, every notebook page shows its figures.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "build"
SRC = BUILD / "docs-src"
EXECUTED = BUILD / "notebooks"
PACKAGE = REPO / "src" / "exo_ilc"
#: Subpackages with a page of their own in the API reference (the top-level modules go on
#: the first page).
API_PAGES = (
    "sim",
    "studies",
    "control",
    "config",
    "dynamics",
    "session",
    "parallel",
    "io",
    "report",
    "viz",
)
CELL_TIMEOUT_S = 600

#: README link targets -> site pages.
_README_LINKS = [
    (re.compile(r"\]\(docs/"), "]("),
    (re.compile(r"\]\(benchmarks/README\.md"), "](benchmarks.md"),
    (re.compile(r"\]\(CHANGELOG\.md"), "](changelog.md"),
]
#: docs/*.md link targets outside docs/ -> site pages.
_DOCS_LINKS = [
    (re.compile(r"\]\(\.\./README\.md"), "](index.md"),
    (re.compile(r"\]\(\.\./benchmarks/README\.md"), "](benchmarks.md"),
    (re.compile(r"\]\(\.\./CHANGELOG\.md"), "](changelog.md"),
]
#: benchmarks/README.md link targets -> site pages.
_BENCH_LINKS = [
    (re.compile(r"\]\(\.\./docs/"), "]("),
    (re.compile(r"\]\(\.\./README\.md"), "](index.md"),
]


def _rewrite(text: str, rules) -> str:
    for pattern, target in rules:
        text = pattern.sub(target, text)
    return text


def _newest_source() -> float:
    return max(p.stat().st_mtime for p in PACKAGE.rglob("*") if p.is_file())


def _execute(path: Path, target: Path) -> None:
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as tmp:
        env_tmp = os.environ.get("TMPDIR")
        os.environ["TMPDIR"] = tmp  # the kernel's temporary folders land here
        try:
            NotebookClient(
                nb,
                timeout=CELL_TIMEOUT_S,
                kernel_name="python3",
                resources={"metadata": {"path": tmp}},
            ).execute()
        finally:
            if env_tmp is None:
                os.environ.pop("TMPDIR", None)
            else:
                os.environ["TMPDIR"] = env_tmp
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_suffix(".partial")
    nbformat.write(nb, partial)
    partial.replace(target)


def executed_notebooks() -> list[Path]:
    """The executed notebooks, executing those missing or older than their sources."""
    newest = _newest_source()
    out = []
    for path in sorted((REPO / "notebooks").glob("*.ipynb")):
        target = EXECUTED / path.name
        fresh = target.exists() and target.stat().st_mtime >= max(path.stat().st_mtime, newest)
        if fresh:
            print(f"  {path.name}: executed copy reused", flush=True)
        else:
            start = time.perf_counter()
            _execute(path, target)
            print(f"  {path.name}: executed in {time.perf_counter() - start:.0f} s", flush=True)
        out.append(target)
    return out


def _module_names(package: Path, dotted: str) -> list[str]:
    names = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).with_suffix("")
        parts = [p for p in rel.parts if p != "__init__"]
        if any(p.startswith("_") for p in parts):
            continue
        names.append(".".join([dotted, *parts]))
    return sorted(set(names))


def api_pages() -> dict[str, str]:
    """Markdown of the API reference pages, by file name under ``api/``."""
    pages = {}
    top = ["exo_ilc"] + [
        f"exo_ilc.{p.stem}" for p in sorted(PACKAGE.glob("*.py")) if not p.stem.startswith("_")
    ]
    body = ["# exo_ilc", "", "The package and its top-level modules.", ""]
    body += [f"::: {name}\n" for name in top]
    pages["index.md"] = "\n".join(body)
    for sub in API_PAGES:
        names = _module_names(PACKAGE / sub, f"exo_ilc.{sub}")
        body = [f"# exo_ilc.{sub}", ""] + [f"::: {name}\n" for name in names]
        pages[f"{sub}.md"] = "\n".join(body)
    return pages


def stage(execute: bool = True) -> Path:
    """Write ``build/docs-src``; returns it."""
    if SRC.exists():
        shutil.rmtree(SRC)
    SRC.mkdir(parents=True)
    readme = (REPO / "README.md").read_text()
    (SRC / "index.md").write_text(_rewrite(readme, _README_LINKS))
    for path in sorted((REPO / "docs").rglob("*")):
        if path.is_dir():
            continue
        target = SRC / path.relative_to(REPO / "docs")
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".md":
            target.write_text(_rewrite(path.read_text(), _DOCS_LINKS))
        else:
            shutil.copy2(path, target)
    bench = (REPO / "benchmarks" / "README.md").read_text()
    (SRC / "benchmarks.md").write_text(_rewrite(bench, _BENCH_LINKS))
    shutil.copy2(REPO / "CHANGELOG.md", SRC / "changelog.md")
    (SRC / "notebooks").mkdir()
    if execute:
        print("notebooks:", flush=True)
        for path in executed_notebooks():
            shutil.copy2(path, SRC / "notebooks" / path.name)
    else:  # the sources as they are, without outputs (a quick look at the site's shape)
        for path in sorted((REPO / "notebooks").glob("*.ipynb")):
            shutil.copy2(path, SRC / "notebooks" / path.name)
    (SRC / "api").mkdir()
    for name, text in api_pages().items():
        (SRC / "api" / name).write_text(text)
    return SRC


#: What a page must not load from elsewhere (the site works offline, nothing is fetched).
_REMOTE = re.compile(
    r"""<(?:script|img|iframe)\b[^>]*\bsrc=["']https?://|"""
    r"""<link\b[^>]*\bhref=["']https?://[^"']*["'][^>]*\brel=["']stylesheet|"""
    r"""<link\b[^>]*\brel=["']stylesheet["'][^>]*\bhref=["']https?://|fonts\.googleapis"""
)


def check_site(site: Path) -> list[str]:
    """What is wrong with a built site (empty when nothing is).

    Every page loads its scripts, styles and images from the site itself, and every notebook
    page shows the notebook's figures (one ``<img>`` at least per figure cell).

    Parameters
    ----------
    site : Path
        The built site (``site/``).
    """
    import json

    problems = []
    for page in sorted(site.rglob("*.html")):
        found = _REMOTE.search(page.read_text(errors="replace"))
        if found:
            problems.append(f"{page.relative_to(site)}: loads {found[0]!r}...")
    for path in sorted((REPO / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        figures = sum("figure" in c.get("metadata", {}).get("tags", []) for c in cells)
        page = site / "notebooks" / f"{path.stem}.html"
        if not page.exists():
            problems.append(f"{page.relative_to(site)}: missing")
            continue
        images = page.read_text().count("<img")
        if images < figures:
            problems.append(f"{page.name}: {images} images for {figures} figure cells")
    return problems


if __name__ == "__main__":
    if sys.argv[1:2] == ["check"]:
        trouble = check_site(REPO / "site")
        print("\n".join(trouble) or "site: every page local, every notebook figure shown")
        sys.exit(1 if trouble else 0)
    stage(execute="--no-execute" not in sys.argv[1:])
