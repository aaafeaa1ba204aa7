"""The declared dependency ranges are true: every lower bound in pyproject.toml is the
version the suite passed on in a lowest-direct resolution (``tests/constraints-lowest.txt``),
and ``tests/constraints.txt`` (the newest package set the suite passed on) satisfies every
declared range.  Both files are refreshed as docs/manual/installing.md says."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def extra(name: str) -> list[Requirement]:
    """The requirements of one optional-dependencies extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(line) for line in project["optional-dependencies"][name]]


def declared() -> list[Requirement]:
    """Direct dependencies and the ``docs`` and ``test`` extras."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(line) for line in project["dependencies"]] + extra("docs") + extra("test")


def test_the_test_extra_installs_the_docs_extra():
    """``pip install -e ".[test]"`` (CI) installs what the site's build needs, at the same
    ranges as ``.[docs]``."""
    test = {str(requirement) for requirement in extra("test")}
    for requirement in extra("docs"):
        assert str(requirement) in test, f"{requirement} is in the docs extra, not in test"


def pins(name: str) -> dict[str, Version]:
    """``name==version`` lines of a constraints file, by canonical name."""
    result = {}
    for line in (ROOT / "tests" / name).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            package, version = line.split("==")
            result[canonicalize_name(package)] = Version(version)
    return result


def lower_bound(requirement: Requirement) -> Version | None:
    bounds = [Version(spec.version) for spec in requirement.specifier
              if spec.operator in (">=", "==", "~=")]
    return min(bounds) if bounds else None


@pytest.mark.parametrize("constraints", ["constraints.txt", "constraints-lowest.txt"])
def test_the_recorded_package_sets_satisfy_the_declared_ranges(constraints):
    pinned = pins(constraints)
    for requirement in declared():
        name = canonicalize_name(requirement.name)
        assert name in pinned, f"{requirement.name} is not in tests/{constraints}"
        assert requirement.specifier.contains(pinned[name]), (str(requirement),
                                                              str(pinned[name]))


def test_every_lower_bound_is_the_version_the_lowest_resolution_passed_on():
    lowest = pins("constraints-lowest.txt")
    for requirement in declared():
        bound = lower_bound(requirement)
        assert bound is not None, f"{requirement.name} has no lower bound"
        assert lowest[canonicalize_name(requirement.name)] == bound, (
            f"{requirement}: tests/constraints-lowest.txt has "
            f"{lowest[canonicalize_name(requirement.name)]}")


def test_the_installed_packages_satisfy_the_declared_ranges():
    from importlib import metadata

    for requirement in declared():
        installed = Version(metadata.version(requirement.name))
        assert requirement.specifier.contains(installed), (str(requirement), str(installed))
