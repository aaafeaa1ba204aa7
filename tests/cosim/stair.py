"""Builder of the test-only "stair" FMUs (tests/cosim/data/stair_model.h, stair2.c,
stair3.c): FMI 2.0 and 3.0, Co-Simulation and Model Exchange from one binary each.

Input ``u`` with its feedthrough ``y = u``; a state ``x`` with ``x' = u``; an output
``count`` that steps up by one at every whole time (a time event); when ``count`` reaches
the parameter ``stop`` the FMU asks to terminate the simulation (the FMI way of its
version and kind).
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import fmpy

from crm_cosim.builtin.registry import compile_shared_library, fmi_headers_dir

DATA = Path(__file__).parent / "data"


def build_stair_fmu(folder: Path, version: str) -> Path:
    """Compile the stair FMU of FMI ``version`` (``"2.0"`` or ``"3.0"``) and pack it into
    ``folder / "stair<2|3>.fmu"``; returns that path."""
    major = version[0]
    name = f"stair{major}"
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="crm-cosim-stair-") as work:
        stage = Path(work)
        platform = fmpy.platform if major == "2" else fmpy.platform_tuple
        library = stage / "binaries" / platform / f"{name}{fmpy.sharedLibraryExtension}"
        compile_shared_library(name, [DATA / f"{name}.c"], [fmi_headers_dir(), DATA], library)
        shutil.copy(DATA / f"{name}.xml", stage / "modelDescription.xml")
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(stage).as_posix())
    return fmu
