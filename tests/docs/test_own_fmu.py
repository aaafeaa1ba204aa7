"""The "Your own FMU in a scenario" section of docs/manual/scenarios.md, run as written: its
Python block built into an FMU with PythonFMU, its TOML block run through ``crm-cosim run``
end to end; the relative-path rules it states (``fmu`` from the scenario file, the log from
the working directory) hold; a ``[controller]`` no phase uses is warned about."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crm_cosim.recording import read_log
from tests.e2e.conftest import ROOT, cli

PAGE = ROOT / "docs" / "manual" / "scenarios.md"
SECTION = "## Your own FMU in a scenario"


def section_blocks() -> dict[str, str]:
    """The section's fenced code blocks by language (one ``python``, one ``toml``)."""
    text = PAGE.read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = text.index("\n## ", start + len(SECTION))
    blocks = re.findall(r"^```(\w+)\n(.*?)^```$", text[start:end], re.S | re.M)
    languages = [language for language, _ in blocks]
    assert sorted(languages) == ["python", "toml"], languages
    return dict(blocks)


@pytest.fixture(scope="module")
def page_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the page's ``forced_vdp.py``, the FMU built from it with the page's
    command, and the page's ``forced_vdp.toml``."""
    folder = tmp_path_factory.mktemp("own-fmu")
    blocks = section_blocks()
    (folder / "forced_vdp.py").write_text(blocks["python"])
    built = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "forced_vdp.py"],
                           cwd=folder, capture_output=True, text=True, timeout=120)
    assert built.returncode == 0, built.stdout + built.stderr
    assert (folder / "ForcedVanDerPol.fmu").is_file()
    (folder / "forced_vdp.toml").write_text(blocks["toml"])
    return folder


def test_the_page_s_scenario_runs_end_to_end(page_folder: Path, tmp_path: Path) -> None:
    # run from another folder: the FMU is found next to the scenario file, the log lands
    # under the working directory (the rules the page and the key table state)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    result = cli("run", page_folder / "forced_vdp.toml", "--quiet", cwd=elsewhere,
                 timeout=600)
    assert result.returncode == 0, result.stderr
    assert "warning" not in result.stderr, result.stderr
    assert result.stdout.startswith("scenario forced_vdp: completed"), result.stdout
    (log,) = (elsewhere / "logs").glob("forced_vdp-*.mcap")
    recovered = read_log(log)
    model = recovered.metrics["models"]["model"]
    assert model["K"] == 4 and model["test"]["test"]["nrmse"] < 0.05  # the page's claims
    control = recovered.metrics["controllers"]["controller"]
    assert control["solver"]["solves"] == 50 and control["solver"]["failures"] == 0
    plant = recovered.plants["vdp"]
    last = plant.t >= 16.5 - 1e-9  # the end of the control phase
    assert np.abs(plant.outputs[plant.t <= 10.0][:, 0]).max() > 1.5  # on the limit cycle
    assert np.linalg.norm(plant.outputs[last], axis=1).max() < 0.15


def test_a_controller_no_phase_uses_is_warned_about(page_folder: Path) -> None:
    text = (page_folder / "forced_vdp.toml").read_text()
    line = 'controller = "controller"        # the [controller] table below\n'
    assert line in text
    unused = page_folder / "unused_controller.toml"
    unused.write_text(text.replace(line, ""))
    result = cli("validate", unused)
    assert result.returncode == 0, result.stderr
    warnings = [w for w in result.stderr.splitlines() if w.startswith("crm-cosim: warning:")]
    assert warnings == [f"crm-cosim: warning: {unused}: controller: no phase uses controller "
                        "'controller', so it never runs (name it in a phase: controller = "
                        '"controller")'], result.stderr
