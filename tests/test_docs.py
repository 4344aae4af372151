"""The shipped copy of the protocol document: equal to the project's original, and holding every section the docs cite."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
COPY = REPO / "docs" / "DESIGN.md"
ORIGINAL = REPO.parent / "shared" / "DESIGN.md"  # the project's single source of truth, beside the repository


def test_the_shipped_design_is_the_projects_when_both_are_here():
    assert COPY.is_file()
    if ORIGINAL.is_file():  # a clone elsewhere has the copy only; beside the project it must not drift
        assert COPY.read_text(encoding="utf-8") == ORIGINAL.read_text(encoding="utf-8"), \
            "docs/DESIGN.md differs from ../shared/DESIGN.md: copy the original over it"


def test_every_design_section_the_docs_cite_exists():
    sections = {int(n) for n in re.findall(r"^## (\d+)\.", COPY.read_text(encoding="utf-8"), flags=re.M)}
    docs = [REPO / "README.md", REPO / "DATASHEET.md", *sorted((REPO / "docs" / "sections").glob("*.md"))]
    cited = {(doc.name, int(n)) for doc in docs for n in re.findall(r"DESIGN §(\d+)", doc.read_text(encoding="utf-8"))}
    assert cited, "the docs cite DESIGN sections as 'DESIGN §N'"
    missing = sorted((name, n) for name, n in cited if n not in sections)
    assert not missing, f"cited DESIGN sections that docs/DESIGN.md does not have: {missing}"
