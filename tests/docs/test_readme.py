"""The README is a front page: at most 200 lines, what the product does first, the quick
start and a picture, then links that resolve; its test command is exactly what CI runs;
the history lives in CHANGELOG.md (Keep a Changelog)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
TEST_COMMAND = 'pip install -e ".[test]" && python -m pytest'


def test_the_readme_is_short_and_starts_with_the_product() -> None:
    lines = README.splitlines()
    assert len(lines) <= 200, len(lines)
    headings = [line for line in lines if line.startswith("## ")]
    assert headings[0] == "## Quick start", headings
    intro = README.split("## Quick start", 1)[0]
    assert "FMU" in intro and "controller" in intro  # what the product does
    assert "<img src=" in intro  # the picture comes before the quick start
    assert "constraints" not in intro.lower()


def test_the_test_command_is_what_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()[-1]
    assert ci == TEST_COMMAND
    assert f"```bash\n{TEST_COMMAND}\n```" in README


def test_every_link_and_picture_of_the_readme_resolves() -> None:
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README)
    targets += re.findall(r'<img src="([^"]+)"', README)
    local = [t for t in targets if not t.startswith(("http://", "https://"))]
    assert local
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, missing


def test_the_changelog_keeps_a_changelog() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert text.startswith("# Changelog\n") and "Keep a Changelog" in text
    assert "## [Unreleased]" in text
    sections = set(re.findall(r"^### (\w+)$", text, re.M))
    assert sections <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
    assert sections


def test_the_docs_state_current_facts() -> None:
    """No lab-notebook phrasing: "before the audit", "in the audit", "today"."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs" / "manual").glob("*.md"))]
    found = []
    for page in pages:
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\b(before the audit|in the audit|today)\b", line, re.I):
                found.append(f"{page.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not found, "\n".join(found)
