"""Every relative link in README.md and docs/*.md points to a file that exists (and to a heading
that exists, when it names one): the README is short and sends readers into docs/, so a moved or
renamed page must not leave it pointing nowhere. Links on the docs pages stay inside docs/ (the
site holds nothing else; `mkdocs build --strict` refuses the others)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from markdown.extensions.toc import slugify

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
PAGES = [REPO / "README.md", *sorted(DOCS.glob("*.md"))]
#: An inline Markdown link or image: [text](target) or [text](target "title").
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def _prose(text: str) -> str:
    """The text outside fenced code blocks and inline code spans (where brackets are code)."""
    text = re.sub(r"^(```|~~~).*?^\1[^\n]*$", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def _links(page: Path) -> list[str]:
    return [m.group(1) for m in LINK.finditer(_prose(page.read_text()))]


def _anchors(page: Path) -> set[str]:
    """The ids the docs site gives the page's headings (Python-Markdown's toc slugs)."""
    headings = re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", _prose(page.read_text()), flags=re.M)
    return {slugify(h, "-") for h in headings}


def _relative(page: Path) -> list[str]:
    return [t for t in _links(page) if not SCHEME.match(t)]


def test_the_pages_have_relative_links_to_check():
    readme = _relative(REPO / "README.md")
    assert any(t.startswith("docs/") for t in readme), readme
    assert "docs/reproduction.md" in readme and "docs/index.md" in readme


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    broken = []
    for target in _relative(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest.relative_to(REPO) if dest.is_relative_to(REPO) else dest}")
            continue
        if page.parent == DOCS and not dest.is_relative_to(DOCS):
            broken.append(f"{target}: outside docs/ (write the path as code instead)")
        if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.relative_to(REPO)}")
    assert not broken, f"{page.relative_to(REPO)}: " + "; ".join(broken)


def test_a_broken_link_is_found(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# Title\n\n[gone](missing.md), [ok](#title), `[code](x.md)`\n\n```\n[block](y.md)\n```\n")
    assert _relative(page) == ["missing.md", "#title"]
    assert "title" in _anchors(page)
