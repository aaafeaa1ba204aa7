"""The scenario schema documents itself: every field has a description (the docs' key table
is generated from them), and ``crm-cosim schema`` writes a valid JSON Schema that the
shipped scenario files satisfy."""

from __future__ import annotations

import inspect
import json
import sys
import tomllib
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator
from pydantic import BaseModel

from crm_cosim.cli import main
from crm_cosim.scenario import schema

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def schema_models() -> list[type[BaseModel]]:
    """The scenario's tables: the schema's own and the components' settings it uses (the
    MPC's, the targets')."""
    return [cls for _, cls in inspect.getmembers(schema, inspect.isclass)
            if issubclass(cls, BaseModel) and cls.__module__.startswith("crm_cosim.")
            and cls.model_fields]


def test_every_field_of_every_scenario_table_has_a_description():
    models = schema_models()
    assert schema.Scenario in models and schema.PlantSpec in models
    assert schema.MPCSettings in models and schema.HoppingTarget in models
    missing = [f"{cls.__name__}.{name}" for cls in models
               for name, field in cls.model_fields.items()
               if not (field.description and field.description.strip())]
    assert not missing, f"fields without description=: {', '.join(missing)}"


def test_the_docs_key_table_has_a_row_per_key():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import scenario_keys
    finally:
        sys.path.remove(str(ROOT / "docs"))
    rows = scenario_keys.key_rows(schema.scenario_json_schema())
    paths = {path.strip("`") for path, *_ in rows}
    for key in ("step_size", "plants[].fmu", "plants[].images.topic", "phases[].excitation.period",
                "model.poly_order", "controller.target.reach_distance", "seeds.random_state",
                "controller.target.hold"):
        assert key in paths
    assert "source" not in paths  # set by the loader, not a key of a file
    assert all(description for *_, description in rows)
    table = scenario_keys.key_table()
    assert table.count("\n") == len(rows) + 1


@pytest.fixture(scope="module")
def written_schema(tmp_path_factory: pytest.TempPathFactory) -> dict:
    output = tmp_path_factory.mktemp("schema") / "scenario.schema.json"
    assert main(["schema", "--output", str(output)]) == 0
    return json.loads(output.read_text(encoding="utf-8"))


def test_the_written_schema_is_a_valid_json_schema(written_schema: dict):
    assert written_schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert written_schema["title"] == "crm-cosim scenario file"
    Draft202012Validator.check_schema(written_schema)
    assert written_schema["additionalProperties"] is False  # unknown keys are errors


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_shipped_scenario_validates_against_the_schema(written_schema: dict,
                                                             path: Path):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    errors = list(Draft202012Validator(written_schema).iter_errors(data))
    assert not errors, [error.message for error in errors]


def test_the_schema_catches_an_unknown_key_and_a_wrong_type(written_schema: dict):
    data = tomllib.loads(SCENARIOS[0].read_text(encoding="utf-8"))
    validator = Draft202012Validator(written_schema)
    assert not validator.is_valid({**data, "step_sise": 0.001})
    assert not validator.is_valid({**data, "step_size": "fast"})


def test_schema_to_stdout(capsys: pytest.CaptureFixture[str]):
    assert main(["schema"]) == 0
    written = json.loads(capsys.readouterr().out)
    assert written["title"] == "crm-cosim scenario file"


@pytest.mark.parametrize("where", ["missing-folder/x.json", "."])
def test_an_output_that_cannot_be_written_is_one_line(where: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]):
    assert main(["schema", "--output", str(tmp_path / where)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("crm-cosim: error: --output "), lines
    assert "Traceback" not in captured.err
