"""The README is a door of at most 200 lines, and every relative link in it and in docs/ leads to
a file of the checkout (and, with a ``#fragment``, to one of that page's headings)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")  # [text](target), ![alt](target)


def _prose(text: str) -> str:
    """``text`` without code blocks and inline code, where brackets are not links."""
    return re.sub(r"`[^`\n]*`", "", re.sub(r"```.*?```", "", text, flags=re.S))


def relative_links(path: Path) -> list[str]:
    links = LINK.findall(_prose(path.read_text(encoding="utf-8")))
    return [t for t in links if not re.match(r"[a-z][a-z0-9+.-]*:", t)]  # http:, mailto:, ...


def anchors(path: Path) -> set[str]:
    """GitHub's fragment of each heading: lower case, punctuation dropped, spaces as hyphens."""
    headings = re.findall(
        r"^#+ (.+)$", re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S), re.M
    )
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_readme_is_a_door():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200


@pytest.mark.parametrize("path", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_relative_links_resolve(path):
    broken = []
    for link in relative_links(path):
        name, _, fragment = link.partition("#")
        target = path.parent / name if name else path
        if not target.exists():
            broken.append(link)
        elif fragment and target.suffix == ".md" and fragment not in anchors(target):
            broken.append(link)
    assert not broken, f"{path.relative_to(ROOT)} has links to no file or heading: {broken}"


def test_the_link_check_sees_links_and_headings():
    readme = relative_links(ROOT / "README.md")
    assert "docs/results/comparison.md" in readme
    assert "held-out-policies-agentspretrainedheldout" in anchors(ROOT / "docs" / "training.md")
