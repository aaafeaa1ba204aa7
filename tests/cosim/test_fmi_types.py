"""Every FMI variable type a plant exchanges, against FMPy, on our own test FMUs
(tests/cosim/data/types2.c, types3.c): FMI 2 and 3, Co-Simulation and Model Exchange,
in-process and isolated.

FMPy's ``simulate_fmu`` drives the same FMU with the same piecewise-constant inputs and the
outputs must agree at FMPy's own ``validate_result`` tolerance (no outlier).  The test FMUs
refuse a discrete input set in Model Exchange's continuous-time mode (as FMI requires and
the Reference FMU Feedthrough does), so a Model Exchange run here also checks that discrete
inputs are set in event mode.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.util import validate_result
from mcap.reader import make_reader

from crm_cosim.cosim import fmi
from crm_cosim.cosim.fmu_plant import open_fmu_plant
from crm_cosim.cosim.orchestrator import Orchestrator
from crm_cosim.errors import FMUError, PlantError, UsageError
from crm_cosim.recording import MCAPRecorder, read_log
from tests.cosim.types import build_types_fmu

STEP, STOP, CHANGE = 0.1, 1.0, 0.5

#: per FMI version: each scalar numeric input, its NumPy type for FMPy, its value from CHANGE
SCALARS = {
    "2.0": [("real_in", np.float64, 1.5), ("real_discrete_in", np.float64, 2.5),
            ("integer_in", np.int32, -7), ("boolean_in", np.bool_, True),
            ("enum_in", np.int32, 3)],
    "3.0": [("f64_in", np.float64, 1.5), ("f64_discrete_in", np.float64, 2.5),
            ("f32_in", np.float32, 3.5), ("int8_in", np.int8, -4), ("uint8_in", np.uint8, 5),
            ("int16_in", np.int16, -6), ("uint16_in", np.uint16, 7),
            ("int32_in", np.int32, -8), ("uint32_in", np.uint32, 9),
            ("int64_in", np.int64, -10), ("uint64_in", np.uint64, 11),
            ("bool_in", np.bool_, True), ("enum_in", np.int64, 2)],
}


@pytest.fixture(scope="module")
def types_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("types")
    return {version: build_types_fmu(folder, version) for version in SCALARS}


def _fmpy_reference(fmu: Path, version: str, kind: str) -> np.ndarray:
    scalars = SCALARS[version]
    dtype = [("time", np.float64)] + [(name, numpy) for name, numpy, _ in scalars]
    before = tuple(1 if name == "enum_in" else 0 for name, _, _ in scalars)  # the starts
    after = tuple(value for _, _, value in scalars)
    table = np.array([(0.0, *before), (CHANGE, *before), (CHANGE, *after), (STOP, *after)],
                     dtype=dtype)
    outputs = [name.replace("_in", "_out") for name, _, _ in scalars] + ["x"]
    return simulate_fmu(str(fmu), fmi_type="CoSimulation" if kind == "cs" else
                        "ModelExchange", stop_time=STOP, output_interval=STEP, input=table,
                        output=outputs)


def _our_run(fmu: Path, version: str, kind: str, isolation: str) -> np.ndarray:
    scalars = SCALARS[version]
    plant = open_fmu_plant(fmu, kind=kind, isolation=isolation,
                           inputs=[name for name, _, _ in scalars])
    outputs = list(plant.output_names)
    rows = []
    try:
        plant.initialize(0.0)
        rows.append((0.0, *plant.outputs))
        for k in range(round(STOP / STEP)):
            t = k * STEP
            if t >= CHANGE - 1e-9:
                plant.inputs[:] = [value for _, _, value in scalars]
            plant.step(t, STEP)
            rows.append((t + STEP, *plant.outputs))
    finally:
        plant.terminate()
    return np.array(rows, dtype=[("time", np.float64)] + [(n, np.float64) for n in outputs])


@pytest.mark.parametrize("isolation", ["none", "process"])
@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_numeric_type_runs_as_fmpy_runs_it(types_fmus, version, kind, isolation):
    ours = _our_run(types_fmus[version], version, kind, isolation)
    reference = _fmpy_reference(types_fmus[version], version, kind)
    assert validate_result(ours, reference) == 0
    final = {name: ours[name][-1] for name in ours.dtype.names}
    for name, _, value in SCALARS[version]:  # the values themselves, with their types
        assert final[name.replace("_in", "_out")] == float(value), name
    assert final["x"] == pytest.approx(1.5 * (STOP - CHANGE), rel=1e-6)


def test_arrays_travel_as_their_elements_with_their_start_values(types_fmus):
    plant = open_fmu_plant(types_fmus["3.0"], inputs=["array_in"], outputs=["array_out"])
    assert plant.input_names == ("array_in[1]", "array_in[2]", "array_in[3]")
    assert [(f.name, f.shape) for f in plant.output_fields] == [("array_out", (3,))]
    plant.initialize(0.0)
    try:
        assert plant.inputs.tolist() == [1.0, 2.0, 3.0]  # the model description's start
        assert plant.outputs.tolist() == [2.0, 4.0, 6.0]
        plant.inputs[:] = [-1.0, 0.5, 10.0]
        plant.step(0.0, STEP)
        assert plant.outputs.tolist() == [-2.0, 1.0, 20.0]
    finally:
        plant.terminate()
    given = open_fmu_plant(types_fmus["3.0"], inputs=["array_in"], outputs=["array_out"],
                           parameters={"array_in": [4, 5, 6]})
    given.initialize(0.0)
    try:
        given.step(0.0, STEP)  # nothing drives it: the start value holds
        assert given.outputs.tolist() == [8.0, 10.0, 12.0]
    finally:
        given.terminate()


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_floats_become_integers_and_booleans_by_rounding_and_clipping(types_fmus, isolation):
    names = ["int8_in", "uint8_in", "uint64_in", "bool_in", "enum_in"]
    plant = open_fmu_plant(types_fmus["3.0"], inputs=names,
                           outputs=[n.replace("_in", "_out") for n in names],
                           isolation=isolation)
    plant.initialize(0.0)
    try:
        plant.inputs[:] = [300.0, -3.4, 2.6, 0.4, 2.5]
        plant.step(0.0, STEP)
        assert plant.outputs.tolist() == [127.0, 0.0, 3.0, 0.0, 2.0]  # 2.5: to even
        plant.inputs[:] = [-300.0, 255.6, 1e30, -0.7, 3.0]
        plant.step(STEP, STEP)
        assert plant.outputs.tolist() == [-128.0, 255.0, float(2**64 - 2**11), 1.0, 3.0]
        plant.inputs[0] = np.nan
        with pytest.raises(PlantError,
                           match=r"^plant 'Types': input 'int8_in' \(Int8\) cannot be set to nan$"):
            plant.step(2 * STEP, STEP)
    finally:
        plant.terminate()


@pytest.mark.parametrize("isolation", ["none", "process"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_strings_and_binaries_travel_as_python_objects(types_fmus, kind, isolation):
    a = open_fmu_plant(types_fmus["3.0"], name="a", kind=kind, isolation=isolation,
                       parameters={"label": 'héllo "x"', "binary_in": "00ff10"})
    b = open_fmu_plant(types_fmus["2.0"], name="b", kind=kind, isolation=isolation)
    assert [(f.name, f.number) for f in a.text_input_fields] == [("string_in", "string"),
                                                                ("binary_in", "binary")]
    assert a.notices == ()  # every variable of the test FMUs is exchanged
    with Orchestrator([a, b], STEP, connections=[("a.string_out", "b.string_in")]) as run:
        run.start()
        assert a.text_outputs == ['héllo "x"', b"\x00\xff\x10"]  # the start values held
        a.text_inputs[1] = b"abc"
        run.run_phase("run", 2 * STEP)
        assert a.text_outputs == ['héllo "x"', b"abc"]
        # the String input is discrete: a Model Exchange plant sets it in event mode
        assert b.text_inputs == b.text_outputs == ['héllo "x"']


def test_what_cannot_be_connected_or_set_is_one_line(types_fmus):
    a = open_fmu_plant(types_fmus["3.0"], name="a")
    b = open_fmu_plant(types_fmus["2.0"], name="b")
    with pytest.raises(UsageError) as refused:
        Orchestrator([a, b], STEP, connections=[("a.string_out", "b.real_in")])
    assert str(refused.value) == (
        "cannot connect 'a.string_out' (string) to 'b.real_in' (number): a number connects "
        "to a number, a string to a string, a binary to a binary")
    with pytest.raises(UsageError, match=r"'a.binary_out' \(binary\) to 'b.string_in'"):
        Orchestrator([a, b], STEP, connections=[("a.binary_out", "b.string_in")])
    with pytest.raises(FMUError, match=r"'label' is a scalar String variable; \['a'\] is a list"):
        open_fmu_plant(types_fmus["3.0"], parameters={"label": ["a"]})
    with pytest.raises(FMUError, match=r"'array_in' has 3 values; 2 given"):
        open_fmu_plant(types_fmus["3.0"], parameters={"array_in": [1, 2]})
    with pytest.raises(FMUError, match=r"'binary_in' is a Binary variable; 'xyz' is not"):
        open_fmu_plant(types_fmus["3.0"], parameters={"binary_in": "xyz"})


def test_clocks_are_named_as_not_exchanged():
    def variable(name, type_, causality, clocks=None):
        return SimpleNamespace(name=name, type=type_, causality=causality, clocks=clocks,
                               dimensions=[])

    described = [variable("tick", "Clock", "input"),
                 variable("sampled", "Float64", "input", clocks=[1]),
                 variable("u", "Float64", "input"), variable("s", "String", "output")]
    assert fmi.not_exchanged(described, "3.0") == ["tick (Clock)", "sampled (Float64, clocked)"]
    assert [v.name for v in fmi.default_io(described, "input", "3.0")] == ["u"]
    assert fmi.io_problem(described[1], "input", "3.0") == (
        "is clocked; clocks and clocked variables are not exchanged")


def test_the_log_records_each_type_as_itself(types_fmus, tmp_path):
    plant = open_fmu_plant(types_fmus["3.0"], name="types", kind="me",
                           parameters={"bool_in": True, "int16_in": -3})
    log = tmp_path / "types.mcap"
    orchestrator = Orchestrator([plant], STEP, observers=[MCAPRecorder(log)])
    orchestrator.start()
    orchestrator.run_phase("run", STOP)
    orchestrator.close()
    with open(log, "rb") as stream:
        messages = [(json.loads(schema.data), json.loads(message.data)) for schema, _, message
                    in make_reader(stream).iter_messages(topics=["/plant/types"])]
    assert len(messages) == round(STOP / STEP)  # one per step (none at t = 0)
    schema, first = messages[0]
    for _, message in messages:
        jsonschema.validate(message, schema)
    outputs = first["outputs"]
    assert outputs["bool_out"] is True and outputs["int16_out"] == -3
    assert isinstance(outputs["int16_out"], int) and isinstance(outputs["f64_out"], float)
    assert outputs["array_out"] == [2.0, 4.0, 6.0]
    assert outputs["string_out"] == "none" and outputs["binary_out"] == ""  # base64
    series = read_log(log).plants["types"]
    assert series.texts["string_out"] == ["none"] * len(messages)
    assert series.texts["binary_out"] == [b""] * len(messages)
    assert series.output("array_out[3]").tolist() == [6.0] * len(messages)
    assert series.output("bool_out").tolist() == [1.0] * len(messages)



def test_an_fmu_of_scheduled_execution_only_is_told_what_it_is(types_fmus, tmp_path):
    import zipfile

    folder = tmp_path / "se"
    with zipfile.ZipFile(types_fmus["3.0"]) as archive:
        archive.extractall(folder)
    description = folder / "modelDescription.xml"
    text = description.read_text()
    text = re.sub(r"<ModelExchange [^>]*/>", "", text)
    text = re.sub(r"<CoSimulation [^>]*/>", '<ScheduledExecution modelIdentifier="types3"/>',
                  text)
    description.write_text(text)
    with pytest.raises(FMUError) as refused:
        open_fmu_plant(folder)
    assert refused.value.one_line() == (
        "FMU se offers only Scheduled Execution (FMI 3 'SE', a scheduler activating its "
        "model partitions), which crm-cosim does not run; a plant needs Co-Simulation or "
        "Model Exchange")


@pytest.mark.parametrize("isolation", ["none", "process"])
@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_inputs_are_written_again_after_an_fmu_state_is_restored(types_fmus, version, kind,
                                                                isolation):
    integer, discrete = ("integer", "real_discrete") if version == "2.0" \
        else ("int32", "f64_discrete")
    plant = open_fmu_plant(types_fmus[version], kind=kind, isolation=isolation,
                           inputs=[f"{integer}_in", f"{discrete}_in", "string_in"],
                           outputs=[f"{integer}_out", f"{discrete}_out", "string_out"])
    plant.initialize(0.0)
    try:
        plant.inputs[:] = [1.0, 1.5]
        plant.text_inputs[0] = "one"
        plant.step(0.0, STEP)
        state = plant.get_state()  # the FMU holds 1, 1.5 and "one" here
        plant.inputs[:] = [5.0, 5.5]
        plant.text_inputs[0] = "five"
        plant.step(STEP, STEP)
        plant.set_state(state, STEP)  # back to 1, 1.5, "one": the plant's say 5, 5.5, "five"
        plant.step(STEP, STEP)
        assert plant.outputs.tolist() == [5.0, 5.5]
        assert plant.text_outputs == ["five"]
        plant.free_state(state)
    finally:
        plant.terminate()


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_the_inputs_say_what_the_fmu_got(types_fmus, isolation, tmp_path):
    names = ["int8_in", "uint16_in", "bool_in", "f64_in"]
    plant = open_fmu_plant(types_fmus["3.0"], name="p", inputs=names,
                           outputs=[n.replace("_in", "_out") for n in names],
                           isolation=isolation)
    log = tmp_path / "inputs.mcap"
    with Orchestrator([plant], STEP, observers=[MCAPRecorder(log)]) as run:
        run.start()
        plant.inputs[:] = [300.0, -0.6, 0.4, 2.5]
        run.run_phase("run", STEP)
        assert plant.inputs.tolist() == [127.0, 0.0, 0.0, 2.5]  # as converted
    with open(log, "rb") as stream:
        message = [json.loads(m.data) for _, _, m in
                   make_reader(stream).iter_messages(topics=["/plant/p"])][-1]
    assert message["inputs"] == {"int8_in": 127, "uint16_in": 0, "bool_in": False,
                                 "f64_in": 2.5}
    assert [message["outputs"][n.replace("_in", "_out")] for n in names] == [127, 0, False, 2.5]


@pytest.mark.parametrize(("parameters", "line"), [
    ({"int8_in": 300}, "'int8_in': 300 is outside the Int8 range -128 … 127"),
    ({"uint64_in": 2**64}, "'uint64_in': 18446744073709551616 is outside the UInt64 range 0 … "
                           "18446744073709551615"),
    ({"f32_in": 1e300}, "'f32_in': 1e+300 is outside the Float32 range (±3.4028235e+38)"),
    ({"enum_in": 0}, "'enum_in': 0 is not one of its enumeration's values (1 red, 2 green, "
                     "3 blue)"),
])
def test_a_parameter_outside_its_range_is_refused_not_wrapped(types_fmus, parameters, line):
    with pytest.raises(FMUError) as refused:
        open_fmu_plant(types_fmus["3.0"], parameters=parameters)
    assert refused.value.one_line() == f"FMU types3.fmu: {line}"
    open_fmu_plant(types_fmus["3.0"], parameters={"uint64_in": 2**64 - 1, "enum_in": 3})


@pytest.mark.parametrize("isolation", ["none", "process"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_a_structural_parameter_sizes_the_arrays_in_configuration_mode(types_fmus, kind,
                                                                       isolation):
    # the test FMU refuses n outside configuration mode, as FMI 3 requires
    plant = open_fmu_plant(types_fmus["3.0"], kind=kind, isolation=isolation,
                           inputs=["array_in"], outputs=["array_out"], parameters={"n": 5})
    assert plant.input_names == tuple(f"array_in[{i}]" for i in range(1, 6))
    plant.initialize(0.0)
    try:
        assert plant.inputs.tolist() == [1.0, 2.0, 3.0, 0.0, 0.0]  # the start, then zeros
        plant.inputs[:] = [1.0, 2.0, 3.0, 4.0, 5.0]
        plant.step(0.0, STEP)
        assert plant.outputs.tolist() == [2.0, 4.0, 6.0, 8.0, 10.0]
    finally:
        plant.terminate()
    with pytest.raises(PlantError, match=r"fmi3ExitConfigurationMode returned error .*n must "
                                         r"be between 1 and 40"):
        bad = open_fmu_plant(types_fmus["3.0"], parameters={"n": 41})
        try:
            bad.initialize(0.0)
        finally:
            bad.terminate()
