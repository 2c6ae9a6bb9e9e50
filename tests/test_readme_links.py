"""The README's links lead somewhere: every ``(#anchor)`` is one of its headings, every relative path exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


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


def test_heading_anchors_follow_github():
    text = "# The main job\n## Why arm_0 ends further off\n```\n# not a heading\n```\n## The main job\n"
    assert heading_anchors(text) == {"the-main-job", "why-arm_0-ends-further-off", "the-main-job-1"}


def test_every_anchor_link_names_a_heading():
    missing = sorted(set(re.findall(r"\]\(#([^)]+)\)", README)) - heading_anchors(README))
    assert not missing, f"README links to anchors no heading has: {missing}"


def test_every_relative_link_exists():
    targets = {link.split("#")[0] for link in re.findall(r"\]\(([^)#][^)]*)\)", README)}
    missing = sorted(t for t in targets if "://" not in t and not (ROOT / t).exists())
    assert not missing, f"README links to files that do not exist: {missing}"
