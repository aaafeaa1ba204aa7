"""Model descriptions are validated (FMPy's validation: the FMI schema and FMI's rules)
when an FMU is read, so a broken one is one line naming the element or variable, the
attribute and the line, not a misleading failure later (issue 25)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from crm_cosim.cosim import open_fmu_plant
from crm_cosim.cosim.fmi import read_fmu
from crm_cosim.errors import FMUError
from tests.cosim.c_fmus import DATA
from tests.cosim.stair import build_stair_fmu

#: (FMI version, what is broken, the change to the description, what the line says)
BROKEN = {
    "2-no-guid": ("2.0", (' guid="{0c5b8a39-2f7e-4c61-9d3a-5e8f1b2c7a40}"', ""),
                  "line 5: Element 'fmiModelDescription': The attribute 'guid' is required "
                  "but missing."),
    "2-no-value-reference": ("2.0", (' valueReference="1"', ""),
                             "line 10: Element 'ScalarVariable': The attribute "
                             "'valueReference' is required but missing."),
    "2-bad-causality": ("2.0", ('causality="input"', 'causality="inptu"'),
                        "line 9: Element 'ScalarVariable', attribute 'causality': [facet "
                        "'enumeration'] The value 'inptu' is not an element of the set"),
    "2-continuous-integer": (
        "2.0", ('variability="fixed" initial="exact"><Real start="1e9"/>',
                'variability="continuous" initial="exact"><Integer start="1"/>'),
        'The variable "stop" (line 14) is of type Integer and must have variability != '
        '"continuous". (and 1 more)'),
    "3-no-token": ("3.0", (' instantiationToken="{7d2e4f10-9a3b-4c8d-b1e6-2f5a8c3d9e71}"',
                           ""),
                   "line 5: Element 'fmiModelDescription': The attribute "
                   "'instantiationToken' is "
                   "required but missing."),
    "3-no-value-reference": ("3.0", ('name="y" valueReference="1"', 'name="y"'),
                             "line 11: Element 'Float64': The attribute 'valueReference' is "
                             "required "
                             "but missing."),
}


@pytest.fixture(scope="module")
def broken(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("broken-descriptions")
    good = {version: build_stair_fmu(folder, version) for version in ("2.0", "3.0")}
    fmus = {}
    for case, (version, (old, new), _) in BROKEN.items():
        xml = (DATA / f"stair{version[0]}.xml").read_text()
        assert xml.count(old) == 1
        fmu = folder / f"{case}.fmu"
        with zipfile.ZipFile(good[version]) as source, zipfile.ZipFile(fmu, "w") as target:
            for member in source.namelist():
                data = source.read(member)
                if member == "modelDescription.xml":
                    data = xml.replace(old, new).encode()
                target.writestr(member, data)
        fmus[case] = fmu
    return fmus


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_description_is_one_line_naming_what_and_where(broken: dict[str, Path],
                                                                case: str) -> None:
    with pytest.raises(FMUError) as caught:
        open_fmu_plant(broken[case], "st")
    line = caught.value.one_line()
    assert line.startswith(f"{broken[case]}: invalid modelDescription.xml: ")
    assert BROKEN[case][2] in line
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_valid_description_reads(tmp_path: Path, version: str) -> None:
    fmu, description = read_fmu(build_stair_fmu(tmp_path, version))
    assert description.modelName == "Stair"
