"""The docs site's assembly (tools/docs_site.py): README links rewritten for the site, and the
check of a built site (nothing loaded from another host, every notebook figure shown)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_site", REPO / "tools" / "docs_site.py")
docs_site = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs_site)


def test_readme_links_point_at_the_site_pages():
    text = "[a](docs/session.md#x) [b](benchmarks/README.md) [c](CHANGELOG.md) [d](#here)"
    got = docs_site._rewrite(text, docs_site._README_LINKS)
    assert got == "[a](session.md#x) [b](benchmarks.md) [c](changelog.md) [d](#here)"


def _site(tmp_path, page: str, images: int) -> Path:
    site = tmp_path / "site"
    (site / "notebooks").mkdir(parents=True)
    (site / "index.html").write_text(page)
    for nb in sorted((REPO / "notebooks").glob("*.ipynb")):
        (site / "notebooks" / f"{nb.stem}.html").write_text('<img src="data:...">' * images)
    return site


def test_a_site_that_loads_nothing_from_elsewhere_and_shows_the_figures_passes(tmp_path):
    page = '<script src="assets/x.js"></script><a href="https://example.org">a link</a>'
    assert docs_site.check_site(_site(tmp_path, page, images=20)) == []


def test_a_remote_script_font_or_missing_figure_is_reported(tmp_path):
    page = '<script src="https://cdn.example/x.js"></script>'
    problems = docs_site.check_site(_site(tmp_path, page, images=0))
    assert any("index.html: loads" in p for p in problems)
    figures = {
        nb.stem: sum(
            "figure" in c["metadata"].get("tags", []) for c in json.loads(nb.read_text())["cells"]
        )
        for nb in (REPO / "notebooks").glob("*.ipynb")
    }
    assert sum(1 for p in problems if "images for" in p) == sum(1 for v in figures.values() if v)
    fonts = '<link href="https://fonts.googleapis.com/css?family=Roboto" rel="stylesheet">'
    assert docs_site.check_site(_site(tmp_path / "f", fonts, images=20))
