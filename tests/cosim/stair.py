"""Builder of the test-only "stair" FMUs (tests/cosim/data/stair_model.h, stair2.c,
stair3.c): FMI 2.0 and 3.0, Co-Simulation and Model Exchange from one binary each.

Input ``u`` with its feedthrough ``y = u``; a state ``x`` with ``x' = u``; an output
``count`` that steps up by one at every whole time (a time event); when ``count`` reaches
the parameter ``stop`` the FMU asks to terminate the simulation (the FMI way of its
version and kind).
"""

from __future__ import annotations

from pathlib import Path

from tests.cosim.c_fmus import build_c_fmu


def build_stair_fmu(folder: Path, version: str) -> Path:
    """Compile the stair FMU of FMI ``version`` (``"2.0"`` or ``"3.0"``) and pack it into
    ``folder / "stair<2|3>.fmu"``; returns that path."""
    return build_c_fmu(folder, f"stair{version[0]}")
