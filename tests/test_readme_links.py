"""The documentation's links lead somewhere: in ``README.md`` and ``docs/**/*.md``, every ``(#anchor)`` is a heading
of the same file, every ``(path#anchor)`` a heading of that file, every relative path exists. The README stays a
product page (short lines, at most 200 of them) and nothing in the docs points outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").rglob("*.md"))]
README_MAX_LINES = 200
README_MAX_WIDTH = 120
DOC_PAGES = ("docs/environment.md", "docs/training.md", "docs/evaluation.md", "docs/results/index.md",
             "docs/not-adopted.md", "docs/architecture.md", "docs/notebook/README.md")
"""The docs pages the README links to (what moved out of it)."""


def heading_anchors(markdown: str) -> set[str]:
    """GitHub's anchors for the headings of ``markdown``: lower case, punctuation dropped, spaces as hyphens,
    ``-1``, ``-2`` … appended to repeated ones. Headings inside fenced code blocks are not headings."""
    text = re.sub(r"```.*?```", "", markdown, flags=re.S)
    seen: dict[str, int] = {}
    anchors = set()
    for title in re.findall(r"^#+ (.+)$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


def links(markdown: str) -> list[tuple[str, str]]:
    """``(path, anchor)`` of every markdown link of ``markdown`` that is not a URL; either part may be empty.
    Link text may span lines (``[text\\nmore](target)``)."""
    targets = re.findall(r"\]\(([^)\s]+)\)", markdown)
    return [tuple(t.split("#", 1)) if "#" in t else (t, "") for t in targets if "://" not in t]


def test_heading_anchors_follow_github():
    text = "# The main job\n## Why arm_0 ends further off\n```\n# not a heading\n```\n## The main job\n"
    assert heading_anchors(text) == {"the-main-job", "why-arm_0-ends-further-off", "the-main-job-1"}


def test_the_results_have_their_own_files():
    assert len(DOCS) > 1, "docs/**/*.md is missing"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_leads_to_a_file_and_heading(doc: Path):
    missing = []
    for path, anchor in links(doc.read_text(encoding="utf-8")):
        target = (doc.parent / path).resolve() if path else doc
        if not target.exists():
            missing.append(f"{path} (no such file)")
        elif anchor and anchor not in heading_anchors(target.read_text(encoding="utf-8")):
            missing.append(f"{path}#{anchor} (no such heading)")
    assert not missing, f"{doc.relative_to(ROOT)} links to: {missing}"


def test_the_readme_is_a_product_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines (at most {README_MAX_LINES})"
    wide = [f"{number}: {len(line)} characters" for number, line in enumerate(lines, 1) if len(line) > README_MAX_WIDTH]
    assert not wide, f"README.md lines over {README_MAX_WIDTH} characters: {wide}"


def test_the_readme_links_every_docs_page():
    linked = {(README.parent / path).resolve() for path, _ in links(README.read_text(encoding="utf-8")) if path}
    missing = [page for page in DOC_PAGES if (ROOT / page).resolve() not in linked]
    assert not missing, f"README.md does not link to {missing}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_points_outside_the_repository(doc: Path):
    text = doc.read_text(encoding="utf-8")
    assert "../shared" not in text, f"{doc.relative_to(ROOT)} refers to ../shared (outside the repository)"
    outside = [path for path, _ in links(text) if path and ROOT not in (doc.parent / path).resolve().parents
               and (doc.parent / path).resolve() != ROOT]
    assert not outside, f"{doc.relative_to(ROOT)} links outside the repository: {outside}"
