"""FMI variable types through ``crm-cosim run`` (issue 25): Integer, Boolean, array and
String variables in connections, numbers as a model's features, a typed log that
``replay`` reads, and one line for a String connected to a number."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.cosim.types import build_types_fmu
from tests.e2e.conftest import check_log, cli, no_traceback

_SCENARIO = '''
name = "types"
step_size = 0.01
connections = [["a.int16_out", "b.f64_in"], ["a.array_out[2]", "b.int8_in"],
               ["a.bool_out", "b.bool_in"], ["a.string_out", "b.string_in"]]

[[plants]]
name = "a"
fmu = "{fmu}"
kind = "{kind}"
isolation = "{isolation}"
start_values = {{ int16_in = -3, bool_in = true, array_in = [1.0, 2.0, 3.0], label = "A" }}

[[plants]]
name = "b"
fmu = "{fmu}"
kind = "{kind}"
isolation = "none"
inputs = ["f64_in", "int8_in", "bool_in", "string_in"]
outputs = ["f64_out", "int8_out", "bool_out", "x", "string_out"]

[[phases]]
name = "train"
duration = 2.0
inputs = ["a.f64_in"]
excitation = {{ type = "schroeder", period = 0.5, n_harmonics = 4, amplitude = 1.0 }}

[model]
type = "dmdc"
features = ["a.x", "a.array_out[1]"]
inputs = ["a.f64_in"]
fit = ["train"]
'''


@pytest.mark.parametrize(("kind", "isolation"), [("cs", "process"), ("me", "none")])
def test_typed_variables_connect_feed_a_model_and_are_logged_as_themselves(
        tmp_path: Path, kind: str, isolation: str) -> None:
    fmu = build_types_fmu(tmp_path, "3.0")
    scenario = tmp_path / "types.toml"
    scenario.write_text(_SCENARIO.format(fmu=fmu.name, kind=kind, isolation=isolation))
    log = tmp_path / "types.mcap"
    result = cli("run", scenario, "--output", log, cwd=tmp_path)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    assert "warning" not in result.stderr  # every variable of the test FMU is exchanged
    check_log(log, "completed")
    with open(log, "rb") as stream:
        last = {channel.topic: json.loads(message.data) for _, channel, message
                in make_reader(stream).iter_messages(topics=["/plant/a", "/plant/b"])}
    a, b = last["/plant/a"], last["/plant/b"]
    assert a["outputs"]["int16_out"] == -3 and a["outputs"]["bool_out"] is True
    assert a["outputs"]["array_out"] == [2.0, 4.0, 6.0]
    assert b["inputs"] == {"f64_in": -3.0, "int8_in": 4, "bool_in": True, "string_in": "A"}
    assert a["outputs"]["string_out"] == "A" and a["outputs"]["binary_out"] == ""
    assert b["outputs"]["int8_out"] == 4 and b["outputs"]["f64_out"] == -3.0
    assert b["outputs"]["x"] == pytest.approx(-3.0 * 2.0, rel=1e-6)
    replayed = cli("replay", log, cwd=tmp_path)
    no_traceback(replayed.stdout, replayed.stderr)
    assert replayed.returncode == 0, replayed.stderr


def test_a_string_connected_to_a_number_is_one_line(tmp_path: Path) -> None:
    fmu = build_types_fmu(tmp_path, "2.0")
    scenario = tmp_path / "strings.toml"
    scenario.write_text(f'''
name = "strings"
step_size = 0.1
connections = [["a.string_out", "b.real_in"]]

[[plants]]
name = "a"
fmu = "{fmu.name}"

[[plants]]
name = "b"
fmu = "{fmu.name}"

[[phases]]
name = "run"
duration = 1.0
''')
    result = cli("run", scenario, cwd=tmp_path)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == (
        f"crm-cosim: error: {scenario}: connections[0]: cannot connect 'a.string_out' "
        "(string) to 'b.real_in' (number): a number connects to a number, a string to a "
        "string, a binary to a binary")


def test_validate_refuses_a_string_into_a_binary_as_run_does(tmp_path: Path) -> None:
    fmu = build_types_fmu(tmp_path, "3.0")
    scenario = tmp_path / "binary.toml"
    scenario.write_text(f'''
name = "binary"
step_size = 0.1
connections = [["a.string_out", "b.binary_in"]]

[[plants]]
name = "a"
fmu = "{fmu.name}"

[[plants]]
name = "b"
fmu = "{fmu.name}"

[[phases]]
name = "run"
duration = 1.0
''')
    line = (f"crm-cosim: error: {scenario}: connections[0]: cannot connect 'a.string_out' "
            "(string) to 'b.binary_in' (binary): a number connects to a number, a string to a "
            "string, a binary to a binary")
    for command in ("validate", "run"):
        result = cli(command, scenario, cwd=tmp_path)
        no_traceback(result.stdout, result.stderr)
        assert result.returncode == 2, (command, result.stderr)
        assert result.stderr.strip().splitlines()[-1] == line, command


def test_an_excitation_drives_the_floating_point_inputs_only(tmp_path: Path) -> None:
    fmu = build_types_fmu(tmp_path, "2.0")
    scenario = tmp_path / "excite.toml"
    scenario.write_text(f'''
name = "excite"
step_size = 0.01

[[plants]]
name = "p"
fmu = "{fmu.name}"
kind = "me"

[[phases]]
name = "train"
duration = 1.0
excitation = {{ type = "sine", amplitude = 2.0, omega = 7.0 }}
''')
    log = tmp_path / "excite.mcap"
    result = cli("run", scenario, "--output", log, cwd=tmp_path)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    with open(log, "rb") as stream:
        inputs = [json.loads(m.data)["inputs"] for _, _, m in
                  make_reader(stream).iter_messages(topics=["/plant/p"])]
    assert {i["enum_in"] for i in inputs} == {1}  # the start value, a legal Colour
    assert {i["integer_in"] for i in inputs} == {0}
    assert {i["boolean_in"] for i in inputs} == {False}
    assert len({i["real_in"] for i in inputs}) > 50
    assert len({i["real_discrete_in"] for i in inputs}) > 50


def test_an_fmu_given_as_the_scenario_is_one_line(tmp_path: Path) -> None:
    fmu = build_types_fmu(tmp_path, "2.0")
    result = cli("run", fmu, cwd=tmp_path)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"crm-cosim: error: {fmu}: not a scenario file (a TOML text) but an FMU; a scenario "
        "names its FMUs under [[plants]] (crm-cosim fmu info shows an FMU's variables)")
