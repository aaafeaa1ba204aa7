"""Build the plate FMU (FMI 2.0 Co-Simulation) and register it as a built-in FMU.

The FMU is a pythonfmu slave (`plate`) that carries this package whole,
so a host that cannot import ``crm_cosim`` still runs it (it needs Python with numpy,
lbmpy and Pillow).  Its ``resources/`` folder holds:

* ``plate_fmu.py`` — the entry module pythonfmu loads: one import of the slave class;
* ``crm_cosim_plate_fmu/`` (`FMU_PACKAGE`) — a stand-in for ``crm_cosim``: an ``__init__.py``,
  copies of the two core modules the package imports relatively (``toolchain.py``, ``errors.py``:
  standard library only) and the package itself as ``plate/`` (its modules, ``coupling.c``, README
  and data).

So the package imports itself and its two parent modules one way, ``from .flow import``
and ``from .. import toolchain``, in the tree and in the FMU alike; the stand-in's name
cannot clash with an installed crm_cosim in the same process.  ``FMU`` is the plate's
registry entry (the ``crm_cosim.fmus`` entry point ``plate`` names it).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from crm_cosim.builtin.registry import BuiltInFMU

from .. import errors, toolchain
from ..errors import FMUBuildError

HERE = Path(__file__).resolve().parent

FMU_PACKAGE = "crm_cosim_plate_fmu"
"""The name of the package inside the FMU that stands in for ``crm_cosim``."""

PARENT_MODULES = (Path(toolchain.__file__).resolve(), Path(errors.__file__).resolve())
"""The core modules the FMU carries: all that the solver and the slave import from the
package's parent (relatively, so that inside the FMU they are these copies)."""

_ENTRY_MODULE = f'''"""The plate FMU's entry module: pythonfmu instantiates its ``plate``.

pythonfmu (0.6.4 to 0.7 at least) executes this module's code again for every instance it
creates, with the module's namespace as globals, and then releases a reference to that
namespace that it never took (``Py_DECREF(pGlobals)`` in ``findClass``).  The first line
takes one reference per execution, so the namespace outlives every instance of a process.
"""

globals().setdefault("_pythonfmu_references", []).append(globals())

from {FMU_PACKAGE}.plate.plate_fmu import plate  # noqa: E402, F401
'''


def _add_initial_unknowns(fmu: Path) -> None:
    """pythonfmu leaves ModelStructure/InitialUnknowns empty; list the calculated outputs."""
    with zipfile.ZipFile(fmu) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    root = ET.fromstring(members["modelDescription.xml"])
    variables = root.find("ModelVariables")
    structure = root.find("ModelStructure")
    if variables is None or structure is None:
        raise FMUBuildError(f"{fmu}: modelDescription.xml lacks ModelVariables/ModelStructure")
    indices = [
        str(i)
        for i, var in enumerate(variables.findall("ScalarVariable"), start=1)
        if var.get("causality") == "output" and var.get("initial") in (None, "calculated")
    ]
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    initial = ET.Element("InitialUnknowns")
    for index in indices:
        ET.SubElement(initial, "Unknown", index=index)
    # FMI 2.0 order inside ModelStructure: Outputs, Derivatives, InitialUnknowns.
    structure.append(initial)
    members["modelDescription.xml"] = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    tmp.replace(fmu)


def stage_resources(work: Path) -> tuple[Path, Path]:
    """Write the FMU's entry module and its stand-in package into ``work``; return both."""
    entry = work / "plate_fmu.py"
    entry.write_text(_ENTRY_MODULE)
    package = work / FMU_PACKAGE
    package.mkdir()
    (package / "__init__.py").write_text(
        '"""The plate FMU\'s stand-in for crm_cosim: its toolchain and errors modules and the '
        'plate package."""\n')
    for module in PARENT_MODULES:
        shutil.copy2(module, package / module.name)
    shutil.copytree(HERE, package / "plate",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "build"))
    return entry, package


def build_plate_fmu(dest: Path | str) -> Path:
    """Build ``plate.fmu`` into directory ``dest`` and return its path."""
    target = Path(dest) / "plate.fmu"
    build_plate_fmu_to(target)
    return target


def build_plate_fmu_to(target: Path | str) -> None:
    """Build the plate FMU into the file ``target`` (any name)."""
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError as exc:
        raise FMUBuildError(
            "building the plate FMU needs pythonfmu (pip install pythonfmu)"
        ) from exc
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    path, modules = list(sys.path), set(sys.modules)
    with tempfile.TemporaryDirectory(prefix="crm_cosim_plate_") as tmp:
        work = Path(tmp)
        entry, package = stage_resources(work)
        try:
            fmu = FmuBuilder.build_FMU(
                entry, dest=work / "out", project_files=[package],
                canGetAndSetFMUstate=True,
            )
        except Exception as exc:  # pythonfmu raises plain exceptions
            raise FMUBuildError(f"pythonfmu could not build the plate FMU: {exc}") from exc
        finally:
            # pythonfmu imports the entry module from the work folder and leaves it on
            # sys.path: forget both, so an FMU loaded later in this process imports its own
            sys.path[:] = path
            for name in set(sys.modules) - modules:
                if name == entry.stem or name.split(".")[0] == FMU_PACKAGE:
                    del sys.modules[name]
        _add_initial_unknowns(Path(fmu))
        shutil.copy2(fmu, target)


def _build(spec: BuiltInFMU, fmi_version: str, target: Path) -> None:
    """The registry's builder: the plate FMU (FMI 2.0 only) into ``target``."""
    build_plate_fmu_to(target)


FMU = BuiltInFMU(
    name="plate",
    description="2D lattice Boltzmann flow over a flexible (immersed elastic filament) or "
                "rigid flat plate at incidence with a leading-edge jet (pythonfmu around "
                "lbmpy; FMI 2.0 CS; time in c/U)",
    source_dir=HERE,
    kinds={"2.0": ("CS",)},
    builder=_build,
    extra_sources=PARENT_MODULES,
    # a step takes milliseconds, so its worker costs nothing measurable, and the PythonFMU
    # runtime (which writes into freed memory at exit unless released) stays out of the run
    isolation="process",
)
"""The plate's entry in the built-in FMU registry (entry point ``crm_cosim.fmus: plate``)."""
