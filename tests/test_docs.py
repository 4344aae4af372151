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


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.M | re.S)
    return {_anchor(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def test_every_relative_link_in_the_docs_reaches_a_file_and_heading():
    docs = [REPO / "README.md", REPO / "DATASHEET.md", REPO / "leaderboard" / "README.md",
            *sorted((REPO / "docs" / "sections").glob("*.md"))]
    broken = []
    for doc in docs:
        for target in LINK.findall(doc.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
                continue
            file, _, anchor = target.partition("#")
            path = (doc.parent / file).resolve() if file else doc
            if not path.exists():
                broken.append(f"{doc.relative_to(REPO)}: {target} (no such file)")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
                broken.append(f"{doc.relative_to(REPO)}: {target} (no such heading)")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_anchor_rule_follows_github():
    assert _anchor("Inference speed (`benchmarks/bench_vdn_infer.py`)") == "inference-speed-benchmarksbench_vdn_inferpy"
    assert _anchor("The README's results section as of session 23") == "the-readmes-results-section-as-of-session-23"
    assert _anchor("Differences from the paper") == "differences-from-the-paper"
