"""A broken model description is one line naming the element, attribute and line, exit 2,
in ``validate`` and ``run`` alike (FMPy's validation when an FMU is read; issue 25)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from tests.cosim.c_fmus import DATA
from tests.cosim.stair import build_stair_fmu
from tests.e2e.conftest import FIXED_POINT, SHORT, cli, one_error_line, sets

_LINE = ("invalid modelDescription.xml: line 5: Element 'fmiModelDescription': The "
         "attribute 'guid' is required but missing.")


@pytest.fixture(scope="module")
def no_guid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("no-guid")
    good = build_stair_fmu(folder, "2.0")
    xml = (DATA / "stair2.xml").read_text().replace(
        ' guid="{0c5b8a39-2f7e-4c61-9d3a-5e8f1b2c7a40}"', "")
    fmu = folder / "no_guid.fmu"
    with zipfile.ZipFile(good) as source, zipfile.ZipFile(fmu, "w") as target:
        for member in source.namelist():
            target.writestr(member, xml.encode() if member == "modelDescription.xml"
                            else source.read(member))
    return fmu


@pytest.mark.parametrize("command", ["validate", "run"])
def test_a_broken_description_is_exit_2_at_its_key(no_guid: Path, tmp_path: Path,
                                                   command: str) -> None:
    log = tmp_path / "x.mcap"
    extra = ["--quiet", "--output", str(log)] if command == "run" else []
    result = cli(command, FIXED_POINT, *extra, *sets(*SHORT, f'plants[0].fmu="{no_guid}"'))
    line = one_error_line(result, 2, f"{FIXED_POINT}: plants[0].fmu: ", _LINE)
    assert str(no_guid) in line
    assert not log.exists()


def test_fmu_info_of_a_broken_description_is_one_line(no_guid: Path) -> None:
    one_error_line(cli("fmu", "info", no_guid), 2, str(no_guid), _LINE)
