"""The shipped text is product text: what the software does and why.

Code, docs, data, protocols, scripts and the README cite the thesis by part, section,
table and equation (e.g. "Paper II Sec. IV-B5, Eq. 10"), never by the line numbers of
its text file, and say nothing of how the work was organised: no issue numbers, no
who-did-what, no account of sessions, rounds or reviews.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = [ROOT / d for d in ("hoid", "experiment", "analysis", "data", "protocols", "docs", "scripts")] \
    + [ROOT / f for f in ("README.md", "Makefile", "pyproject.toml", "setup.py")]
SUFFIXES = (".py", ".md", ".toml", ".txt", ".sh", ".cfg")

#: what the text must not say, by kind; each pattern is shown failing on an example below
FORBIDDEN: dict[str, re.Pattern[str]] = {
    # line numbers of the thesis' text file, plain or disguised as the end of a section range
    "thesis line numbers": re.compile(
        r"\b(?:lines?|ll?\.)\s*\d{3,4}\b"
        r"|\b(?:Sec|Secs|Eq|Eqs|Table|Tables|App|Ch|Fig|Paper I{1,2})\.?\s*[\w.\-]*?[–-]\d{3,4}\b(?![.,]\d)"
        r"|\.txt:\d+|seed lines|seeds? README"
        r"|\b[Tt]he seed (gives|says|text|prints)"),
    # issue and pull-request references
    "issue reference": re.compile(
        r"\b(?:[Ii]ssues?|PRs?|[Pp]ull request)\s*#?\d+\b|(?<![\w&/#:;])#\d{1,4}\b(?![0-9a-fA-F;])|issue §"),
    # who did what, and how the work was organised
    "process text": re.compile(
        r"(?i)\bthis session\b|\b(?:earlier|previous|last|next|this) round\b|\bthe reviewers?\b"
        r"|\b(?:code|independent) review\b|\bwe (?:fixed|added|changed|moved|removed|replaced|rewrote|decided)\b"
        r"|\bthe issue (?:asks|asked|quotes|says|wants|requires|names|lists)\b|\bas (?:the issue|requested)\b"
        r"|\bStatus \(lead|\b[Oo]ther engineers\b|\bengineers'|\bfiled by (?:a|an|the) (?:session|helper|reviewer)\b|\bafter the fix\b|\bbefore a fix\b"
        r"|\|\s*issue\s*\|"),
}


def _lines():
    for base in SHIPPED:
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file() and p.suffix in SUFFIXES)
        for p in files:
            for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
                yield p, i, line


def test_shipped_text_is_product_text():
    bad = [f"{p.relative_to(ROOT)}:{i}: {kind}: {line.strip()[:100]}"
           for p, i, line in _lines() for kind, rx in FORBIDDEN.items() if rx.search(line)]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("kind,text", [
    ("thesis line numbers", "the thesis does not print them (Paper II Sec. IV-B1–860; Paper I Sec. IV-A–547)"),
    ("thesis line numbers", "see lines 1089–1160 of the text"),
    ("thesis line numbers", "Table III (l. 892)"),
    ("thesis line numbers", "000_3cba21e72b668d9b.txt:558"),
    ("issue reference", "closes issue 12"),
    ("issue reference", "as asked in #12"),
    ("issue reference", "(issue #7)"),
    ("process text", "Linear stays the default because the issue asks for it"),
    ("process text", "where the issue quotes ~10 s"),
    ("process text", "this session moved the loop"),
    ("process text", "we fixed the window"),
    ("process text", "as in the earlier round"),
    ("process text", "the reviewer found two copies"),
    ("process text", "| issue | command | result |"),
    ("process text", "¹ before a fix: one slow frame"),
])
def test_the_check_catches(kind, text):
    assert FORBIDDEN[kind].search(text), text


@pytest.mark.parametrize("text", [
    "Paper II Sec. IV-B5, Eq. 10", "App. Tables 1.1–1.3", "Prelim. Eqs. 6.18–6.26", "seeds 1000–1039",
    "crest factors 2.751–2.753", "color:#222;", "185–231° for τ_f", "the report's issues table",
    "Paper I Sec. IV-A", "a session of 46 runs", "12 800 steps",
])
def test_the_check_passes_product_text(text):
    assert not any(rx.search(text) for rx in FORBIDDEN.values()), text
