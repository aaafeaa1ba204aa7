"""Build the plate FMU (FMI 2.0 Co-Simulation) from the sources in this package.

The FMU is a pythonfmu slave (``plate_fmu.py``) with a copy of the solver (``solver.py``,
``structure.py``, ``immersed.py`` and ``native.py`` as ``resources/plate_*.py``), so a host
that cannot import ``crm_cosim`` still runs it (it needs Python with numpy and lbmpy).
"""

from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from crm_cosim.errors import FMUBuildError

HERE = Path(__file__).resolve().parent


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
    with tempfile.TemporaryDirectory(prefix="crm_cosim_plate_") as tmp:
        work = Path(tmp)
        script = work / "plate_fmu.py"
        shutil.copy2(HERE / "plate_fmu.py", script)
        resources = []
        for module in ("solver", "structure", "immersed", "native"):
            resources.append(work / f"plate_{module}.py")
            shutil.copy2(HERE / f"{module}.py", resources[-1])
        try:
            fmu = FmuBuilder.build_FMU(
                script, dest=work / "out", project_files=resources,
                canGetAndSetFMUstate=True,
            )
        except Exception as exc:  # pythonfmu raises plain exceptions
            raise FMUBuildError(f"pythonfmu could not build the plate FMU: {exc}") from exc
        _add_initial_unknowns(Path(fmu))
        shutil.copy2(fmu, target)
