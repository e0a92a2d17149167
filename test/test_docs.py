"""The README and docs/: every link resolves, every file named exists, every page is reachable.

A link is ``[text](target)`` with a relative target: its file must exist
(relative to the page) and its ``#anchor``, if any, must be a heading of
that page (GitHub's slugs). A path in backticks (``src/.../x.py``,
``furuta_gap/diagnose.py``, a module's or a test's file name) must name a
file of the repository, so that a moved module cannot leave its old path
behind in the docs. No ROS needed.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))

#: Files the docs name that the tools write, not the repository's.
WRITTEN = {"metadata.yaml", "augmented_plant.yaml", "gap.json", "report.html", "summary.json",
           "truth_plant.yaml"}

LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
CODE_PATH = re.compile(r"`([A-Za-z0-9_./-]+\.(?:py|yaml|md|mat|csv))`")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    out, in_code = set(), False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        elif not in_code and line.startswith("#"):
            out.add(slug(line.lstrip("#")))
    return out


def broken_links(page: Path) -> list[str]:
    found = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):          # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            found.append(f"{page.name}: link {target}: no file {file}")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            found.append(f"{page.name}: link {target}: no heading #{anchor} in {file.name}")
    return found


def _candidates(name: str) -> list[Path]:
    packages = sorted((ROOT / "src").glob("furuta_*"))
    out = [ROOT / name, ROOT / "test" / name, ROOT / "examples" / "rigs" / name,
           ROOT / "params" / name, ROOT / "scenarios" / name, ROOT / "bench" / name]
    out += [p / name for p in packages] + [p / p.name / name for p in packages]
    first, _, rest = name.partition("/")
    if first.startswith("furuta_"):
        out.append(ROOT / "src" / first / first / rest)
    return out


def missing_files(page: Path) -> list[str]:
    found = []
    for name in CODE_PATH.findall(page.read_text()):
        if Path(name).name in WRITTEN or name.startswith(("/", "~", "runs/")):
            continue
        if not any(c.exists() for c in _candidates(name)):
            found.append(f"{page.name}: `{name}` is no file of the repository")
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_links_and_named_files_resolve(page):
    problems = broken_links(page) + missing_files(page)
    assert not problems, "\n".join(problems)


def test_every_page_of_docs_is_reachable_from_the_readme():
    linked = {(ROOT / t.partition("#")[0]).resolve()
              for t in LINK.findall((ROOT / "README.md").read_text()) if t.startswith("docs/")}
    orphans = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not orphans, f"docs pages no README link reaches: {orphans}"


def test_the_readme_stays_a_way_in():
    """About 10 KB: what it is, the two commands, the graph, the verbs, where to read on."""
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) < 12_000, len(text.encode())
    for needed in ("scripts/furuta demo", "scripts/test", "## The graph", "## The `furuta` verbs",
                   "## Where to read on"):
        assert needed in text, needed


def test_the_checks_find_a_broken_link_and_a_stale_path(tmp_path):
    page = tmp_path / "page.md"
    (tmp_path / "other.md").write_text("# A heading\n")
    page.write_text("[ok](other.md#a-heading) [gone](nope.md) [bad](other.md#nope)\n"
                    "`src/furuta_sim/furuta_sim/model.py` `furuta_bringup/verb_gap.py`\n")
    links = broken_links(page)
    assert len(links) == 2 and "nope.md" in links[0] and "#nope" in links[1]
    stale = missing_files(page)
    assert stale == ["page.md: `furuta_bringup/verb_gap.py` is no file of the repository"]
