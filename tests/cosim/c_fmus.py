"""Build a test-only FMU from its C source and model description in tests/cosim/data:
``<name>.c`` compiled against the FMI headers into ``binaries/<platform>/<name>.so``,
beside ``<name>.xml`` as ``modelDescription.xml``, zipped into ``<name>.fmu``."""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import fmpy

from crm_cosim.builtin.registry import compile_shared_library, fmi_headers_dir

DATA = Path(__file__).parent / "data"


def build_c_fmu(folder: Path, name: str) -> Path:
    """Compile ``DATA/<name>.c`` (FMI 2 when the name ends in 2, else 3) and pack it with
    ``DATA/<name>.xml`` into ``folder / "<name>.fmu"``; returns that path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"crm-cosim-{name}-") as work:
        stage = Path(work)
        platform = fmpy.platform if name.endswith("2") else fmpy.platform_tuple
        library = stage / "binaries" / platform / f"{name}{fmpy.sharedLibraryExtension}"
        compile_shared_library(name, [DATA / f"{name}.c"], [fmi_headers_dir(), DATA], library)
        shutil.copy(DATA / f"{name}.xml", stage / "modelDescription.xml")
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(stage).as_posix())
    return fmu
