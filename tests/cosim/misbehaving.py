"""Builder of the test-only FMU that misbehaves on demand (tests/cosim/data/misbehaving.c).

One FMI 2.0 binary offers Co-Simulation and Model Exchange: a state x with x' = -x + u,
outputs y = x and z = x^2.  When the simulated time reaches the parameter ``fail_at`` it
does the fault picked by the Integer parameter ``fault`` (see :data:`FAULTS`); parameter
``hang_seconds`` is the wall time of the hang, ``x0`` the initial state.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import fmpy

from crm_cosim.builtin.registry import compile_shared_library, fmi_headers_dir

DATA = Path(__file__).parent / "data"

#: A scenario running the FMU (as ``misbehaving.fmu`` beside it) for 2 s of training; the
#: fault's parameters are its plant's, to be set per run (``plants.solver.parameters.*``).
SCENARIO = '''
name = "misbehaving"
step_size = 0.01

[[plants]]
name = "solver"
fmu = "misbehaving.fmu"
outputs = ["y", "z"]
parameters = { fault = 0, fail_at = 0.5, hang_seconds = 120.0 }

[[phases]]
name = "train"
duration = 2.0
excitation = { type = "schroeder", period = 0.5, n_harmonics = 8, amplitude = 0.5 }
'''


#: The values of the FMU's ``fault`` parameter (0 is no fault).
FAULTS: dict[str, int] = {"abort": 1, "segfault": 2, "exit": 3, "hang": 4, "error": 5, "nan": 6}


def misbehaving_scenario_folder(folder: Path) -> Path:
    """``folder`` with ``misbehaving.fmu`` and ``misbehaving.toml`` (:data:`SCENARIO`)."""
    build_misbehaving_fmu(folder)
    (Path(folder) / "misbehaving.toml").write_text(SCENARIO)
    return Path(folder)


def build_misbehaving_fmu(folder: Path) -> Path:
    """Compile ``misbehaving.c`` for this platform and pack it with its model description
    into ``folder / "misbehaving.fmu"`` (replacing any FMU there); returns that path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / "misbehaving.fmu"
    with tempfile.TemporaryDirectory(prefix="crm-cosim-misbehaving-") as work:
        stage = Path(work)
        library = (stage / "binaries" / fmpy.platform
                   / f"misbehaving{fmpy.sharedLibraryExtension}")
        compile_shared_library("misbehaving", [DATA / "misbehaving.c"], [fmi_headers_dir()],
                               library)
        shutil.copy(DATA / "misbehaving.xml", stage / "modelDescription.xml")
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(stage).as_posix())
    return fmu
