"""Sweep fixtures: a folder with a short Lorenz base scenario (by absolute path) and a
misbehaving FMU scenario, and a writer of sweep files."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: the fixed-point scenario, short: 3.5 s simulated (about 1-3 s per run)
SHORT = ["phases.control.duration=0.5", "model.n_init=2", "model.k_range=[2, 8]",
         "model.n_clusters=6", "phases.test.duration=1.0"]


def sweep_file(folder: Path, name: str, body: str, base: str | Path | None = None,
               overrides: list[str] | None = None) -> Path:
    """Write ``folder/name.toml``: the base (default: the fixed-point scenario), ``set``
    (default: :data:`SHORT`) and ``body``."""
    base = base or ROOT / "scenarios" / "lorenz_fixed_point.toml"
    overrides = SHORT if overrides is None else overrides
    listed = ", ".join(f'"{item}"' for item in overrides)
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\nbase = "{base}"\nset = [{listed}]\n{body}')
    return path


@pytest.fixture(scope="session")
def misbehaving_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.cosim.misbehaving import misbehaving_scenario_folder

    return misbehaving_scenario_folder(tmp_path_factory.mktemp("sweep-fmu"))
