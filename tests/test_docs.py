"""The README and docs/ describe the software as it is, and their links lead somewhere.

Two things a reader relies on: the pages cite no numbered work periods of the team or issue
numbers (the history is the git log), and every relative link, and every ``#anchor`` in
one, points at a file and a heading that exist (GitHub's anchor rules).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: A numbered work period ("session 13", "sessions 8-11", an anchor "#session-13-..."), an
#: issue reference ("issue 8", "issues 2/3", "#25"), or the retired history page.
DIARY = re.compile(
    r"\bsessions?[\s_-]*\d+"
    r"|\bissues?[\s_-]*#?\d+"
    r"|(?<![\w&/#])#\d+\b"
    r"|figures-history",
    re.IGNORECASE,
)
_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[(?P<text>[^\]]*)\]\((?P<target>[^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HEADING = re.compile(r"^#{1,6}\s+(?P<title>.+?)\s*#*\s*$", re.MULTILINE)


def _ids(paths: list[Path]) -> list[str]:
    return [str(p.relative_to(ROOT)) for p in paths]


def without_code(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans (neither holds links)."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def github_anchor(title: str) -> str:
    """The anchor GitHub gives a heading: lowercase, punctuation removed, spaces to '-'."""
    text = _LINK.sub(lambda m: m.group("text"), title).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every heading anchor of a markdown page (repeated headings get -1, -2, ...)."""
    seen: dict[str, int] = {}
    found = set()
    for match in _HEADING.finditer(_FENCE.sub("", text)):
        slug = github_anchor(match.group("title"))
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        found.add(slug if count == 0 else f"{slug}-{count}")
    return found


def relative_links(text: str) -> list[str]:
    """The link targets of a page that are not URLs (relative paths and ``#anchors``)."""
    targets = [m.group("target") for m in _LINK.finditer(without_code(text))]
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.IGNORECASE)]


def broken_links(page: Path) -> list[str]:
    """The relative links of ``page`` whose file or heading does not exist."""
    broken = []
    for target in relative_links(page.read_text()):
        path_part, _, anchor = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest}")
        elif anchor and (dest.suffix != ".md" or anchor not in anchors(dest.read_text())):
            broken.append(f"{target}: no heading #{anchor} in {dest.name}")
    return broken


@pytest.mark.parametrize("page", DOCS, ids=_ids(DOCS))
def test_the_page_cites_no_work_periods_or_issue_numbers(page: Path) -> None:
    text = page.read_text()
    hits = [
        f"line {text.count(chr(10), 0, m.start()) + 1}: {m.group(0)!r}"
        for m in DIARY.finditer(text)
    ]
    assert not hits, f"{page.name} reads as a diary: {hits}"


@pytest.mark.parametrize("page", DOCS, ids=_ids(DOCS))
def test_every_relative_link_of_the_page_resolves(page: Path) -> None:
    assert broken_links(page) == []


def test_the_diary_pattern_finds_what_it_is_for() -> None:
    for diary in ("in session 13", "Sessions 8-11", "(#session-12-where)", "issue 8", "see #25"):
        assert DIARY.search(diary), diary
    for fine in ("a session-scoped fixture", "issue a command", "colour #1a9641", "p99 235 us"):
        assert not DIARY.search(fine), fine


def test_anchors_follow_githubs_rules() -> None:
    page = "# The real UR5e (`--backend ur`)\n## Speed (`bench_sim.py`)\n## Figures\n## Figures\n"
    assert anchors(page) == {
        "the-real-ur5e---backend-ur",
        "speed-bench_simpy",
        "figures",
        "figures-1",
    }
    assert anchors("```sh\n# not a heading\n```\n") == set()


def test_a_missing_file_or_heading_is_reported(tmp_path: Path) -> None:
    (tmp_path / "other.md").write_text("# Present\n")
    page = tmp_path / "page.md"
    page.write_text(
        "[ok](other.md#present) [web](https://example.org/x) `[code](nowhere.md)`\n"
        "[gone](missing.md) [no heading](other.md#absent) [self](#here)\n\n## Here\n"
    )
    assert [b.split(":")[0] for b in broken_links(page)] == ["missing.md", "other.md#absent"]
