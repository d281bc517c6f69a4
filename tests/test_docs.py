"""The repository is self-contained: its references to the thesis notes resolve inside docs/.

* No file cites the digest that lived outside the repository (a clone cannot see it).
* Every ``thesis-notes §N.M`` and ``thesis-notes erratum K`` cited anywhere (code, tests, README,
  benchmarks) names a section heading or an erratum entry of docs/thesis-notes.md, and so does every
  bare ``erratum K`` (the code cites errata only by the notes' numbers).
* Every ``tests/<file>.py::<test>`` that the notes name as the check of a correction exists.
"""
from __future__ import annotations

import fnmatch
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTES = ROOT / "docs" / "thesis-notes.md"
SKIP_DIRS = {".git", ".venv", "results", "__pycache__", "node_modules", ".pytest_cache"}
SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini"}
#: the retired reference forms, spelled so that this file does not contain them itself
RETIRED = ("DIG" + "EST", "../" + "shared")


def _text_files() -> list[Path]:
    out = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        for f in filenames:
            path = Path(dirpath) / f
            if path.suffix in SUFFIXES or f == "Makefile":
                out.append(path)
    return sorted(out)


FILES = _text_files()


def _anchors() -> tuple[set[str], set[int]]:
    text = NOTES.read_text()
    sections = set(re.findall(r"^#{2,4} §(\d+(?:\.\d+)*)\s", text, flags=re.M))
    errata = {int(k) for k in re.findall(r"^#{2,4} Erratum (\d+) — ", text, flags=re.M)}
    return sections, errata


#: "thesis-notes" followed by a chain of keys: "§2.1", "§2.1, §4.3", "§2.1, erratum 5", "errata 15, 16"
_CHAIN = re.compile(r"thesis-notes\s+((?:(?:§\d+(?:\.\d+)*|errat(?:um|a)\s+\d+(?:\s*(?:,|and|–|/)\s*\d+)*)"
                    r"(?:\s*(?:,|and)\s*)?)+)")


def _cited_keys(text: str) -> tuple[set[str], set[int]]:
    sections: set[str] = set()
    errata: set[int] = set()
    for chain in _CHAIN.findall(text):
        sections.update(re.findall(r"§(\d+(?:\.\d+)*)", chain))
        for group in re.findall(r"errat(?:um|a)\s+(\d+(?:\s*(?:,|and|–|/)\s*\d+)*)", chain):
            errata.update(int(k) for k in re.findall(r"\d+", group))
    for num in re.findall(r"\berratum\s+(\d+)", text):
        errata.add(int(num))
    return sections, errata


def test_the_notes_number_their_sections_and_errata():
    sections, errata = _anchors()
    assert {"0", "1.1", "2.1", "2.2.2", "5.2", "10.5", "13", "14", "15"} <= sections
    assert errata == set(range(1, max(errata) + 1)), "errata are numbered 1 … K without gaps"


def test_no_reference_to_the_external_digest():
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
            for p in FILES for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
            if any(word in line for word in RETIRED)]
    assert not hits, "cite docs/thesis-notes.md (thesis-notes §N.M) instead:\n" + "\n".join(hits)


def test_every_cited_key_exists_in_the_notes():
    sections, errata = _anchors()
    missing = []
    for p in FILES:
        if p == NOTES:
            continue
        cited_s, cited_e = _cited_keys(p.read_text(errors="replace"))
        missing += [f"{p.relative_to(ROOT)}: thesis-notes §{k}" for k in sorted(cited_s - sections)]
        missing += [f"{p.relative_to(ROOT)}: erratum {k}" for k in sorted(cited_e - errata)]
    assert not missing, "keys cited but absent from docs/thesis-notes.md:\n" + "\n".join(missing)


def test_the_citation_parser_reads_chains():
    s, e = _cited_keys("(thesis-notes §2.1, erratum 5) thesis-notes §2.2, §2.3, §10 and thesis-notes errata 15, 16;"
                       " also (erratum 13)")
    assert s == {"2.1", "2.2", "2.3", "10"} and e == {5, 13, 15, 16}


def _defined_tests() -> dict[str, set[str]]:
    return {p.name: set(re.findall(r"^def (test_\w+)\(", p.read_text(), flags=re.M))
            for p in (ROOT / "tests").glob("test_*.py")}


@pytest.mark.parametrize("doc", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_tests_named_in_the_notes_exist(doc):
    defined = _defined_tests()
    everywhere = set().union(*defined.values())
    missing = []
    for paragraph in re.split(r"\n\s*\n|\n(?=#)", doc.read_text()):
        current = None
        for m in re.finditer(r"tests/(test_\w+\.py)|(?:::|`)(test_[\w*]+)", paragraph):
            if m.group(1):
                current = m.group(1)
                if current not in defined:
                    missing.append(f"tests/{current}")
                continue
            pattern = m.group(2)
            pool = defined.get(current, set()) if current else everywhere
            if not fnmatch.filter(pool, pattern):
                missing.append(f"tests/{current or '*'}::{pattern}")
    assert not missing, f"{doc.name} names tests that do not exist:\n" + "\n".join(missing)


def test_the_notes_own_cross_references_resolve():
    """Inside the notes every "§N.M" is one of their keys (thesis sections are written "thesis Sec. N.M")."""
    sections, _ = _anchors()
    body = "\n".join(line for line in NOTES.read_text().splitlines() if not line.startswith("#"))
    assert set(re.findall(r"§(\d+(?:\.\d+)*)", body)) <= sections
