"""Package layout that pyproject.toml cannot express: ship ``fmus/`` and ``scenarios/`` as
package data.

The sources of the C FMUs live in ``fmus/<name>/`` at the top of the repository; they are
installed as ``crm_cosim/fmu_sources/<name>/`` so that ``crm_cosim.builtin`` can build the
FMUs after a plain (non-editable) ``pip install .``.  Build outputs are excluded.  The
shipped scenarios (``scenarios/*.toml``, ``scenarios/sweeps/*.toml``) are installed as
``crm_cosim/scenarios/`` (``crm_cosim.builtin.shipped``: ``crm-cosim scenarios``).  The
plate case study (``crm_cosim/plate``) ships its C source (``coupling.c``), its README and
its force log (``data/*.csv``) as package data.
"""

from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).parent


def fmu_source_files() -> list[str]:
    """Every file under fmus/ except build outputs, relative to fmus/."""
    files = []
    for path in (ROOT / "fmus").rglob("*"):
        relative = path.relative_to(ROOT / "fmus")
        if not path.is_file() or path.suffix in (".fmu", ".pyc"):
            continue
        if "build" in relative.parts[1:2] or "__pycache__" in relative.parts:
            continue
        files.append(relative.as_posix())
    return sorted(files)


setup(
    packages=find_packages(include=["crm_cosim", "crm_cosim.*"])
    + ["crm_cosim.fmu_sources", "crm_cosim.scenarios"],
    package_dir={"crm_cosim.fmu_sources": "fmus", "crm_cosim.scenarios": "scenarios"},
    package_data={"crm_cosim.fmu_sources": fmu_source_files(),
                  "crm_cosim.scenarios": ["*.toml", "sweeps/*.toml"],
                  "crm_cosim.plate": ["*.c", "README.md", "data/*.csv"]},
)
