"""``crm-cosim layout``: the Foxglove layout of a scenario, the shipped layouts, and that
every message path of a layout resolves in a real log of the scenario."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from crm_cosim.runner.layout import field, foxglove_layout, message_paths, plant_path
from crm_cosim.scenario import load_scenario
from tests.runner.conftest import FIXED_POINT, ROOT, SHORT, ShortRun, cli

LAYOUTS = ROOT / "docs" / "layouts"
PLATE = ROOT / "scenarios" / "plate_high_lift.toml"
#: shipped layout -> the scenario it is generated from
SHIPPED = {"lorenz.json": FIXED_POINT, "plate.json": PLATE}

#: one element of a message path after the topic: .name or ."quoted", then [index]s
_ELEMENT = re.compile(r'\.(?:([A-Za-z0-9_-]+)|"((?:[^"\\]|\\.)*)")((?:\[-?\d+\])*)')


def resolve(message: Any, path: str) -> Any:
    """The value ``path`` (the part after the topic, e.g. ``.outputs.x`` or
    ``.target.point[0]``) names in ``message``; ``KeyError``/``IndexError`` if none."""
    position, value = 0, message
    while position < len(path):
        match = _ELEMENT.match(path, position)
        assert match, f"not a message path element: {path[position:]!r}"
        name = match.group(1) if match.group(1) is not None \
            else re.sub(r"\\(.)", r"\1", match.group(2))
        value = value[name]
        for index in re.findall(r"\[(-?\d+)\]", match.group(3)):
            value = value[int(index)]
        position = match.end()
    return value


def split_topic(path: str, topics: set[str]) -> tuple[str, str]:
    """(topic, the rest): the longest topic of the log that ``path`` starts with."""
    candidates = [t for t in topics if path == t or path.startswith(t + ".")]
    assert candidates, f"{path}: no topic of the log"
    topic = max(candidates, key=len)
    return topic, path[len(topic):]


def layout_of(scenario: Path, *overrides: str) -> dict[str, Any]:
    return json.loads(foxglove_layout(load_scenario(scenario, overrides=overrides)))


def panels(node: Any) -> list[dict[str, Any]]:
    """Every panel of a layout's JSON data."""
    if isinstance(node, dict):
        found = [node] if node.get("type") == "panel" else []
        return found + [p for value in node.values() for p in panels(value)]
    if isinstance(node, list):
        return [p for value in node for p in panels(value)]
    return []


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_layouts_are_the_generated_ones(name: str) -> None:
    """docs/layouts/*.json are what ``crm-cosim layout`` writes now (regenerate with
    ``crm-cosim layout scenarios/<scenario>.toml --output docs/layouts/<name>``)."""
    shipped = (LAYOUTS / name).read_text(encoding="utf-8")
    assert foxglove_layout(load_scenario(SHIPPED[name])) == shipped, (
        f"docs/layouts/{name} is out of date: crm-cosim layout "
        f"{SHIPPED[name].relative_to(ROOT)} --output docs/layouts/{name}")


def test_layout_command_writes_the_file_and_stdout(tmp_path: Path) -> None:
    out = tmp_path / "lorenz.json"
    written = cli("layout", str(FIXED_POINT), "--output", str(out))
    assert written.returncode == 0, written.stderr
    assert written.stdout.strip() == f"layout: {out}"
    assert out.read_text(encoding="utf-8") == (LAYOUTS / "lorenz.json").read_text("utf-8")
    printed = cli("layout", str(FIXED_POINT), "--set", "plants.lorenz.name='flow'")
    assert printed.returncode == 0, printed.stderr
    paths = message_paths(json.loads(printed.stdout))
    assert "/plant/flow.outputs.z" in paths and "/plant/lorenz.outputs.z" not in paths


@pytest.mark.parametrize(("args", "expected"), [
    (["scenarios/missing.toml"], "scenarios/missing.toml: scenario file not found"),
    ([str(FIXED_POINT), "--set", "model.n_clusters=-1"], "model.n_clusters"),
    ([str(FIXED_POINT), "--output", "/nonexistent/dir/layout.json"],
     "--output /nonexistent/dir/layout.json: cannot write the layout"),
])
def test_layout_errors_are_one_line(args: list[str], expected: str) -> None:
    result = cli("layout", *args)
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("crm-cosim: error: "), result.stderr
    assert expected in lines[0]


def test_the_layouts_have_their_panels() -> None:
    for name, scenario in SHIPPED.items():
        layout = json.loads((LAYOUTS / name).read_text(encoding="utf-8"))
        assert layout["version"] == 1 and layout["content"]["type"] == "tabs"
        assert [tab["title"] for tab in layout["content"]["tabs"]] == \
            ["Run", "Control", "Run info"]
        kinds = defaultdict(list)
        for panel in panels(layout):
            kinds[panel["panelType"]].append(panel["config"])
        assert {"Plot", "StateTransitions", "Log", "RawMessages"} <= set(kinds), name
        assert [c["topicToRender"] for c in kinds["Log"]] == ["/events"]
        assert {c["topicPath"] for c in kinds["RawMessages"]} == {"/metrics", "/run/config"}
        labels = [s["value"] for c in kinds["StateTransitions"] for s in c["paths"]]
        assert "/crm/state.label" in labels
        series = [s["value"] for c in kinds["Plot"] for s in c["paths"]]
        spec = load_scenario(scenario)
        plant = spec.plants[0]
        for feature in spec.model.features:  # measured, predicted next, target
            assert plant_path(plant.name, "outputs", feature) in series
        n = len(spec.model.features)
        assert {f"/mpc.predicted_next[{i}]" for i in range(n)} <= set(series)
        assert {f"/mpc.target.point[{i}]" for i in range(n)} <= set(series)
        assert plant_path(plant.name, "inputs", spec.model.inputs[0]) in series
        images = [c["imageMode"]["imageTopic"] for c in kinds.get("Image", [])]
        assert images == ([plant.image_topic] if plant.image_topic else []), name
    plate = json.loads((LAYOUTS / "plate.json").read_text(encoding="utf-8"))
    assert "/plate/vorticity" in message_paths(plate)
    assert "/plant/plate.outputs.tip_angle" in message_paths(plate)  # every output


def test_every_path_resolves_in_a_log_of_the_scenario(short_run: ShortRun) -> None:
    """Each topic the layout names is in the short run's log, and each field path gives a
    number (a string for the phase) in a real message of that topic."""
    layout = layout_of(FIXED_POINT, *SHORT)
    messages: dict[str, list[Any]] = defaultdict(list)
    with open(short_run.log, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            messages[channel.topic].append(json.loads(message.data))
    for path in message_paths(layout):
        topic, rest = split_topic(path, set(messages))
        if not rest:
            continue
        values = []
        for message in messages[topic]:
            try:
                values.append(resolve(message, rest))
            except (KeyError, IndexError, TypeError):
                pass
        assert values, f"{path}: in no message of {topic}"
        kind = str if path == "/crm/state.phase" else (int, float)
        assert any(isinstance(v, kind) and not isinstance(v, bool) for v in values), path
    active = [m for m in messages["/mpc"] if m["active"]]
    assert active and all(m["predicted_next"] == m["predicted"][1] for m in active)


def test_field_names_that_are_not_plain_are_quoted() -> None:
    assert field("C_L_dot") == "C_L_dot" and field("u-jet") == "u-jet"
    assert field("der(x)") == '"der(x)"'
    assert field("body.pos") == '"body.pos"'
    assert field('a"b\\c') == '"a\\"b\\\\c"'
    assert plant_path("fmu", "outputs", "der(x)") == '/plant/fmu.outputs."der(x)"'
    assert resolve({"outputs": {'a"b.c': 1.5}}, '.outputs."a\\"b.c"') == 1.5
