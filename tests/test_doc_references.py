"""Every reference in the code and the READMEs points into the repository's own docs.

A citation names the document by its path in the tree (``docs/ALGORITHMS.md §2.3``,
``docs/PROTOCOLS.md §1.4a``, ``docs/STACK.md §3``, ``docs/ARCHITECTURE.md §2``) and every
section it cites exists there as a numbered heading. A bare ``§x`` (a continuation such
as "(§3.5, §6)") must exist in one of the documents the file cites by path. Nothing
points outside the repository (a team folder, a style guide, an issue number).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("ALGORITHMS", "PROTOCOLS", "STACK", "ARCHITECTURE")
SCANNED = sorted(
    [
        p
        for top in ("carnav_env", "controllers", "hw", "benchmarks", "tests", "examples")
        for p in (ROOT / top).rglob("*")
        if p.suffix in (".py", ".md", ".toml") and "__pycache__" not in p.parts
    ]
    + [ROOT / "README.md", ROOT / "pyproject.toml", ROOT / ".ci" / "run"]
)
"""The code, the tests, the READMEs and the CI script (docs/ itself is checked separately)."""

SECTION = r"\d+(?:\.\d+)?[a-z]?"
CITATION = re.compile(
    rf"(?P<path>docs/)?\b(?P<doc>{'|'.join(DOCS)})(?P<md>\.md)?"
    rf"(?P<secs>(?:[ ,]*(?:§|and )\s*{SECTION}(?:\s*[–-]\s*{SECTION})?)*)"
)
"""A document name and the sections right after it (``docs/X.md §1.2–1.3, §2``)."""
BARE = re.compile(rf"§\s*(?P<a>{SECTION})(?:\s*[–/-]\s*§?(?P<b>{SECTION}))?")
OUTSIDE = re.compile(
    r"\.\./shared|/work/|\bshared/|seed-paper|(?-i:\bSTYLE\b)|design card|the brief"
    r"|\bissues?\s*#?\d+",
    re.IGNORECASE,
)
"""References to documents outside the repository."""


def headings(doc: str) -> set[str]:
    """Section numbers of ``docs/DOC.md``'s headings (``## 6.`` → 6, ``### 1.4a`` → 1.4a)."""
    path = ROOT / "docs" / f"{doc}.md"
    if not path.is_file():
        return set()
    text = path.read_text(encoding="utf-8")
    return {m.group(1) for m in re.finditer(rf"^#{{2,4}} ({SECTION})\.?\s", text, re.M)}


SECTIONS = {doc: headings(doc) for doc in DOCS}


def sections_of(secs: str) -> list[str]:
    """Every section number in a citation's tail, both ends of a range included."""
    out = []
    for m in BARE.finditer(secs.replace("and ", "§")):
        out += [m.group("a")] + ([m.group("b")] if m.group("b") else [])
    return out


def problems(path: Path, root: Path = ROOT) -> list[str]:
    """The bad references in one file, as ``file:line: why`` (``file`` relative to ``root``)."""
    text = path.read_text(encoding="utf-8")
    rel = path.relative_to(root)
    if rel == Path("tests/test_doc_references.py"):
        return []
    out = []
    cited: set[str] = set()
    claimed: set[int] = set()  # offsets of § signs already checked as part of a citation
    for m in CITATION.finditer(text):
        if not (m.group("secs") or m.group("md")):
            continue  # the bare word (a variable such as rl.ALGORITHMS)
        line = text.count("\n", 0, m.start()) + 1
        doc = m.group("doc")
        if not (m.group("path") and m.group("md")):
            out.append(f"{rel}:{line}: cite docs/{doc}.md, not {m.group(0).strip()!r}")
        cited.add(doc)
        for s in sections_of(m.group("secs")):
            if s not in SECTIONS[doc]:
                out.append(f"{rel}:{line}: docs/{doc}.md has no §{s}")
        claimed |= {m.start("secs") + i for i, c in enumerate(m.group("secs")) if c == "§"}
    for m in BARE.finditer(text):
        if m.start() in claimed:
            continue
        line = text.count("\n", 0, m.start()) + 1
        secs = [m.group("a")] + ([m.group("b")] if m.group("b") else [])
        if not cited:
            out.append(f"{rel}:{line}: §{m.group('a')} without a docs/*.md cited in the file")
        elif not any(all(s in SECTIONS[d] for s in secs) for d in cited):
            out.append(f"{rel}:{line}: §{'–'.join(secs)} is in none of {sorted(cited)}")
    for m in OUTSIDE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        out.append(f"{rel}:{line}: points outside the repository: {m.group(0)!r}")
    return out


def test_the_docs_have_the_sections_the_code_cites():
    for doc in ("ALGORITHMS", "PROTOCOLS", "STACK"):
        assert SECTIONS[doc], f"docs/{doc}.md has no numbered headings"


@pytest.mark.parametrize("path", SCANNED, ids=lambda p: str(p.relative_to(ROOT)))
def test_references_point_into_the_repository(path):
    assert problems(path) == []


@pytest.mark.parametrize("path", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_the_docs_point_nowhere_outside_the_repository(path):
    text = path.read_text(encoding="utf-8")
    assert [m.group(0) for m in OUTSIDE.finditer(text)] == []


def test_the_checker_catches_each_kind_of_bad_reference(tmp_path):
    (tmp_path / "x").mkdir()
    bad = tmp_path / "x" / "m.py"
    bad.write_text(
        '"""ALGORITHMS §2.3 and docs/ALGORITHMS.md §9.9 (PROTOCOLS.md §1.2).\n\n'
        "See §4.1, §1.4a, STYLE §11, ../shared/notes and issue 8.\n"
        '"""\nALGORITHMS = {}\n',
        encoding="utf-8",
    )
    found = problems(bad, tmp_path)
    assert found == [
        "x/m.py:1: cite docs/ALGORITHMS.md, not 'ALGORITHMS §2.3'",
        "x/m.py:1: docs/ALGORITHMS.md has no §9.9",
        "x/m.py:1: cite docs/PROTOCOLS.md, not 'PROTOCOLS.md §1.2'",
        "x/m.py:3: §11 is in none of ['ALGORITHMS', 'PROTOCOLS']",
        "x/m.py:3: points outside the repository: 'STYLE'",
        "x/m.py:3: points outside the repository: '../shared'",
        "x/m.py:3: points outside the repository: 'issue 8'",
    ]
    good = tmp_path / "x" / "ok.py"
    good.write_text('"""docs/ALGORITHMS.md §2.3–2.4 (§4.1, §6); rl.ALGORITHMS."""\n')
    assert problems(good, tmp_path) == []
    lone = tmp_path / "x" / "lone.py"
    lone.write_text("# §2.4 B\n")
    assert problems(lone, tmp_path) == ["x/lone.py:1: §2.4 without a docs/*.md cited in the file"]
