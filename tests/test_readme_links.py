"""The documentation's links lead somewhere: in ``README.md`` and ``docs/**/*.md``, every ``(#anchor)`` is a heading
of the same file, every ``(path#anchor)`` a heading of that file, every relative path exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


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
    """``(path, anchor)`` of every markdown link of ``markdown`` that is not a URL; either part may be empty."""
    targets = re.findall(r"\]\(([^)\s]+)\)", markdown)
    return [tuple(t.split("#", 1)) if "#" in t else (t, "") for t in targets if "://" not in t]


def test_heading_anchors_follow_github():
    text = "# The main job\n## Why arm_0 ends further off\n```\n# not a heading\n```\n## The main job\n"
    assert heading_anchors(text) == {"the-main-job", "why-arm_0-ends-further-off", "the-main-job-1"}


def test_the_results_have_their_own_files():
    assert len(DOCS) > 1, "docs/results/*.md is missing"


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
