"""Builder of the test-only "types" FMUs (tests/cosim/data/types_model.h, types2.c,
types3.c): FMI 2.0 and 3.0, Co-Simulation and Model Exchange from one binary each.

One input of every numeric type of the version, each echoed by an output (``<t>_in`` →
``<t>_out``); in FMI 3 an array ``array_in`` (Float64[3]) with ``array_out = 2 array_in``;
a String input and output and a String parameter ``label``; a state ``x`` with
``x' = f64_in`` (FMI 3) or ``real_in`` (FMI 2).  In Model Exchange the FMU refuses a
discrete input set in continuous-time mode, as FMI requires.
"""

from __future__ import annotations

from pathlib import Path

from tests.cosim.c_fmus import build_c_fmu


def build_types_fmu(folder: Path, version: str) -> Path:
    """Compile the types FMU of FMI ``version`` (``"2.0"`` or ``"3.0"``) and pack it into
    ``folder / "types<2|3>.fmu"``; returns that path."""
    return build_c_fmu(folder, f"types{version[0]}")
