"""The documentation a clone of arcollide ships: every reference in it and to it resolves.

Docstrings cite the docs as ``docs/<file>.md, <Section>``; the markdown files
link to each other with relative paths and ``#anchors``. A cited section
that was renamed, a link to a file that moved, or a reference to a document
the repository does not contain leaves a reader with nothing to find.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = sorted([*(ROOT / "arcollide").rglob("*.py"), *(ROOT / "tests").rglob("*.py")])
MARKDOWN = sorted([ROOT / "README.md", ROOT / "data" / "README.md", *(ROOT / "docs").glob("*.md")])
# "docs/method.md, Momentum observer": the file, then the section name.
CITATION = re.compile(r"docs/([\w-]+\.md), ([^\n]+)")
MD_PATH = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.md)\b")
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _headings(path: Path) -> list[str]:
    """Heading texts of a markdown file, markup removed, outside code blocks."""
    out, fenced = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"#{1,6} ", line):
            out.append(line.lstrip("#").strip().replace("`", ""))
    return out


def _anchors(path: Path) -> set[str]:
    """The ``#anchors`` GitHub makes of a file's headings (lower case, punctuation dropped,
    spaces to hyphens, repeats numbered)."""
    seen: dict[str, int] = {}
    out = set()
    for text in _headings(path):
        slug = re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _flat(path: Path) -> str:
    """File text with every run of whitespace one space (citations wrap in docstrings)."""
    return re.sub(r"\s+", " ", path.read_text(encoding="utf-8"))


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_the_docs_exist_and_have_sections():
    for name in ("method.md", "formats.md"):
        assert len(_headings(ROOT / "docs" / name)) > 10, name


def test_every_citation_names_a_section_that_exists():
    problems = []
    for source in SOURCES:
        for match in CITATION.finditer(_flat(source)):
            doc = ROOT / "docs" / match.group(1)
            if not doc.is_file():
                problems.append(f"{_rel(source)} cites {_rel(doc)}, which does not exist")
            elif not any(match.group(2).startswith(h) for h in _headings(doc)):
                problems.append(f"{_rel(source)} cites '{match.group(0)[:80]}': no section of {_rel(doc)} "
                                "starts that text")
    assert not problems, "\n".join(problems)


def test_every_markdown_file_the_code_names_is_in_the_repository():
    problems = []
    for source in SOURCES:
        for name in sorted(set(MD_PATH.findall(source.read_text(encoding="utf-8")))):
            if not ((ROOT / name).is_file() or (ROOT / "docs" / name).is_file()):
                problems.append(f"{_rel(source)} refers to {name}, which the repository does not contain")
    assert not problems, "\n".join(problems)


def test_relative_links_and_anchors_resolve():
    problems = []
    for page in MARKDOWN:
        for target in LINK.findall(page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://", target) or target.startswith("mailto:"):
                continue
            file_part, _, anchor = target.partition("#")
            dest = (page.parent / file_part).resolve() if file_part else page
            if not dest.exists():
                problems.append(f"{_rel(page)} links to {target}: no such file")
            elif anchor and anchor not in _anchors(dest):
                problems.append(f"{_rel(page)} links to {target}: no such section")
    assert not problems, "\n".join(problems)
