"""The documentation site builds with ``mkdocs build --strict`` (the repository's
``mkdocs.yml``, found by default): a broken link or anchor, a page missing from the
navigation, or an API reference that does not resolve fails; every class on the API page
shows its parameters as a table, and no raw Sphinx role is left in a docstring."""

from __future__ import annotations

import html
import importlib
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    build = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(target)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    return target


def test_the_site_builds_strictly(site: Path):
    for page in ("index.html", "model/index.html", "scenarios/index.html",
                 "architecture/index.html", "api/index.html", "plate/index.html"):
        assert (site / page).is_file(), page
    assert (site / "plate" / "validation.png").is_file()  # the plate page's figures


def test_the_api_page_renders_the_main_objects(site: Path):
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    for name in ("crm_cosim.model.ClusterRegressionModel", "crm_cosim.control.mpc.ClusterMPC",
                 "crm_cosim.cosim.fmu_plant.open_fmu_plant", "crm_cosim.runner.run_scenario",
                 "crm_cosim.scenario.load_scenario"):
        assert f'id="{name}"' in api, name
    assert 'id="crm_cosim.model.ClusterRegressionModel.fit"' in api  # members too


def test_the_scenario_key_table_is_generated(site: Path):
    page = (site / "scenarios" / "index.html").read_text(encoding="utf-8")
    assert "<!-- scenario-keys -->" not in page  # the marker was replaced
    assert "<code>controller.<wbr>target.<wbr>reach_distance</code>" in page
    assert "Library degree p." in page  # a description from schema.py


_SPHINX_ROLE = re.compile(r":(func|class|mod|meth|attr|data|exc|obj|py:\w+):(<code>|`)")
_HEADING = re.compile(r'<h\d id="(crm_cosim[^"]*)" class="doc doc-heading"')
_CLASS = re.compile(r'<div class="doc doc-object doc-class">\s*<h\d id="(crm_cosim[^"]*)"')


def _runtime_object(path: str) -> object:
    """The object a dotted path names: the longest importable module, then attributes."""
    parts = path.split(".")
    for split in range(len(parts), 0, -1):
        try:
            found: object = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for name in parts[split:]:
            found = getattr(found, name)
        return found
    raise ImportError(path)


def _parameter_rows(section: str) -> dict[str, str]:
    """Name and description text of each row of a section's "Parameters:" table."""
    title = section.find('doc-section-title">Parameters:')
    if title < 0:
        return {}
    table = section[title:section.find("</table>", title)]
    rows = {}
    for row in re.findall(r'<tr class="doc-section-item">(.*?)</tr>', table, re.S):
        cells = re.findall(r"<td>(.*?)</td>", row, re.S)
        name = re.sub(r"<[^>]+>", "", cells[0]).strip()
        description = html.unescape(re.sub(r"<[^>]+>", "", cells[2])).strip()
        rows[name] = description
    return rows


def test_every_class_on_the_api_page_has_a_parameter_table(site: Path):
    """Each class's constructor parameters (its signature, without ``*args``/``**kwargs``)
    are rows of its "Parameters:" table, each with a description: what a Google docstring
    parsed as Sphinx, or a class without ``Args:``, would not give."""
    page = (site / "api" / "index.html").read_text(encoding="utf-8")
    headings = [(match.start(), match.group(1)) for match in _HEADING.finditer(page)]
    classes = set(_CLASS.findall(page))
    assert len(classes) > 20, sorted(classes)
    problems = []
    for index, (start, path) in enumerate(headings):
        if path not in classes:
            continue
        end = headings[index + 1][0] if index + 1 < len(headings) else len(page)
        try:
            signature = inspect.signature(_runtime_object(path))
        except (TypeError, ValueError):  # exceptions: (*args, **kwargs) of their own
            continue
        wanted = [parameter.name for parameter in signature.parameters.values()
                  if parameter.kind not in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD)]
        rows = _parameter_rows(page[start:end])
        missing = [name for name in wanted if name not in rows]
        undescribed = [name for name in wanted if rows.get(name) == ""]
        if missing or undescribed:
            problems.append(f"{path}: no row for {missing}, no description for {undescribed}")
    assert not problems, "\n".join(problems)


def test_the_model_s_parameters_render_with_types_and_defaults(site: Path):
    page = (site / "api" / "index.html").read_text(encoding="utf-8")
    start = page.index('id="crm_cosim.model.ClusterRegressionModel"')
    section = page[start:page.index('id="crm_cosim.model.ClusterRegressionModel.fit"')]
    assert "<th>Type</th>" in section and "<th>Default</th>" in section
    assert "n_clusters" in _parameter_rows(section)
    assert 'href="#crm_cosim.model.decomposition.Decomposition"' in section  # a link


def test_no_page_shows_a_raw_sphinx_role(site: Path):
    for page in site.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        roles = sorted({match.group(0) for match in _SPHINX_ROLE.finditer(text)})
        assert not roles, f"{page.relative_to(site)}: {roles}"


def test_the_home_page_lists_every_page_of_the_navigation():
    import yaml  # mkdocs' own dependency (PyYAML)

    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8").split(
        "\nhooks:", 1)[0])  # the nav comes before the tags PyYAML's safe loader cannot read
    pages = [next(iter(item.values())) for item in config["nav"]]
    home = (ROOT / "docs" / "manual" / "index.md").read_text(encoding="utf-8")
    missing = [page for page in pages if page != "index.md" and f"]({page})" not in home]
    assert not missing, missing


def test_the_key_table_and_code_blocks_do_not_break_identifiers(site: Path):
    css = (site / "stylesheets" / "extra.css").read_text(encoding="utf-8")
    assert "word-break: normal" in css and "pre-wrap" in css
    assert "stylesheets/extra.css" in (site / "scenarios" / "index.html").read_text(
        encoding="utf-8")
