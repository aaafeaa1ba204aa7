"""Builder of the test-only "types" FMUs (tests/cosim/data/types_model.h, types2.c,
types3.c): FMI 2.0 and 3.0, Co-Simulation and Model Exchange from one binary each.

One input of every numeric type of the version, each echoed by an output (``<t>_in`` →
``<t>_out``); in FMI 3 an array ``array_in`` (Float64[3]) with ``array_out = 2 array_in``;
a String input and output and a String parameter ``label``; a state ``x`` with
``x' = f64_in`` (FMI 3) or ``real_in`` (FMI 2).  In Model Exchange the FMU refuses a
discrete input set in continuous-time mode, as FMI requires.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import fmpy

from crm_cosim.builtin.registry import compile_shared_library, fmi_headers_dir

DATA = Path(__file__).parent / "data"


def build_types_fmu(folder: Path, version: str) -> Path:
    """Compile the types FMU of FMI ``version`` (``"2.0"`` or ``"3.0"``) and pack it into
    ``folder / "types<2|3>.fmu"``; returns that path."""
    major = version[0]
    name = f"types{major}"
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="crm-cosim-types-") as work:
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
