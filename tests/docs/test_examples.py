"""The python examples of the documentation's model and control pages run as written.

The python blocks between ``<!-- section:NAME -->`` and ``<!-- /section:NAME -->`` of a
page (``docs/manual/<page>.md``) are executed in order in one namespace (later blocks use
names of earlier ones), in a temporary working directory with a ``logs/`` folder.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

MANUAL = Path(__file__).resolve().parents[2] / "docs" / "manual"

#: section -> the page that holds it
PAGES = {"model": "model.md", "control": "control.md"}


def python_blocks(section: str) -> list[str]:
    """The ```python blocks of ``section`` on its page."""
    text = (MANUAL / PAGES[section]).read_text(encoding="utf-8")
    body = re.search(rf"<!-- section:{section} -->(.*?)<!-- /section:{section} -->", text,
                     re.S)
    assert body, f"{PAGES[section]} has no section {section!r}"
    return re.findall(r"```python\n(.*?)```", body.group(1), re.S)


@pytest.mark.parametrize("section", sorted(PAGES))
def test_documentation_examples_run(section: str, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = python_blocks(section)
    assert blocks, f"no python examples in section {section!r}"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "logs").mkdir()
    namespace: dict[str, object] = {"__name__": f"docs_{section}"}
    for index, block in enumerate(blocks):
        code = compile(block, f"docs/manual/{PAGES[section]}[block {index}]", "exec")
        exec(code, namespace)  # noqa: S102 - the project's own documentation
