"""A Foxglove layout for a scenario's log: scenario in, layout JSON text out.

`foxglove_layout` builds, with the Foxglove SDK's `foxglove.layouts`, a layout
whose panels name the scenario's own topics and fields (``crm-cosim layout``; the shipped
``docs/layouts/*.json``).  It has three tabs:

* **Run**: per plant a plot of the outputs the model uses, one of its other outputs and
  one of its inputs, and the images of a plant with ``[plants.images]`` (the plate's
  vorticity); the cluster label and the phase as state transitions, with the distance to
  the nearest centroid (a cluster model only); the ``/events`` log;
* **Control** (a scenario with controllers): per controller, one plot per model feature
  with the plant's measured output, the MPC's first predicted step and the target point,
  and one plot of the MPC's input against the plant input it drives;
* **Run info**: ``/metrics`` (the summary) and ``/run/config`` (the resolved scenario,
  versions, seeds) as raw messages.

The message paths follow Foxglove's message-path syntax: a field whose name is not made of
letters, digits, ``_`` and ``-`` is written in double quotes (`field`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence

import foxglove.layouts as fl

from crm_cosim.cosim.naming import resolve_variable
from crm_cosim.runner.build import controller_topic
from crm_cosim.scenario import Scenario, check_plant_variables

#: plant name -> (input names, output names), in the order of the plant's channel
PlantIO = Mapping[str, tuple[Sequence[str], Sequence[str]]]

#: measured, predicted, target: one colour each in every control plot
MEASURED, PREDICTED, TARGET = "#1f77b4", "#ff7f0e", "#2ca02c"

_PLAIN_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


def field(name: str) -> str:
    """One message-path field: ``name`` as is when it is a plain name (letters, digits,
    ``_``, ``-``), else in double quotes with ``\\`` and ``"`` escaped (``"der(x)"``)."""
    if _PLAIN_NAME.match(name):
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def plant_path(plant: str, kind: str, variable: str) -> str:
    """The message path of a plant variable: ``/plant/<plant>.<kind>.<variable>``, with
    ``kind`` ``"inputs"`` or ``"outputs"``."""
    return f"/plant/{plant}.{kind}.{field(variable)}"


def plant_io(scenario: Scenario) -> dict[str, tuple[list[str], list[str]]]:
    """Each plant's inputs and outputs as its log channel has them: the scenario's lists,
    or else the FMU's (or replayed file's) defaults, as the run builds the plants.  Reads
    each FMU's modelDescription (a [`ScenarioError`][crm_cosim.errors.ScenarioError] when one is
    missing)."""
    info = check_plant_variables(scenario)
    io: dict[str, tuple[list[str], list[str]]] = {}
    for spec in scenario.plants:
        found = info[spec.name]
        given = {**spec.parameters, **spec.start_values}
        io[spec.name] = (found.columns(spec.inputs or found.default_inputs, given),
                         found.columns(spec.outputs or found.default_outputs, given))
    return io


def _plot(title: str, series: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=series, show_legend=True, legend_display="floating",
        show_plot_values_in_legend=True, is_synced=True))


def _column(*contents: fl.Content, proportions: Sequence[float] | None = None
            ) -> fl.Content:
    return _split("column", contents, proportions)


def _row(*contents: fl.Content, proportions: Sequence[float] | None = None) -> fl.Content:
    return _split("row", contents, proportions)


def _split(direction: str, contents: Sequence[fl.Content],
           proportions: Sequence[float] | None) -> fl.Content:
    if len(contents) == 1:
        return contents[0]
    weights = list(proportions) if proportions is not None else [1.0] * len(contents)
    return fl.SplitContainer(direction=direction,  # type: ignore[arg-type]
                             items=[fl.SplitItem(proportion=w, content=c)
                                    for w, c in zip(weights, contents, strict=True)])


def _plant_panels(scenario: Scenario, io: PlantIO) -> list[fl.Content]:
    """Per plant: its outputs plot (the model features' apart from the other outputs,
    whose scales differ) above its inputs plot, its image beside them."""
    features = set()
    for model in scenario.all_models.values():
        for feature in model.features:
            features.add(resolve_variable(feature, io, 1))
    panels: list[fl.Content] = []
    for spec in scenario.plants:
        inputs, outputs = io[spec.name]
        modelled = [v for i, v in enumerate(outputs) if (spec.name, i) in features]
        others = [v for v in outputs if v not in modelled]
        plots: list[fl.Content] = []
        for title, group in (("model features", modelled), ("outputs" if not modelled
                                                              else "other outputs", others)):
            if group:
                plots.append(_plot(f"{spec.name}: {title}", [
                    fl.PlotSeries(value=plant_path(spec.name, "outputs", v), label=v)
                    for v in group]))
        if inputs:
            plots.append(_plot(f"{spec.name}: inputs", [
                fl.PlotSeries(value=plant_path(spec.name, "inputs", v), label=v,
                              line_interpolation="step") for v in inputs]))
        content = _column(*plots, proportions=[2.0] * (len(plots) - bool(inputs))
                          + [1.0] * bool(inputs))
        if spec.image_topic is not None:
            image = fl.ImagePanel(title=f"{spec.name}: images", config=fl.ImageConfig(
                image_mode=fl.ImageModeConfig(image_topic=spec.image_topic)))
            content = _row(content, image, proportions=[3.0, 2.0])
        panels.append(content)
    return panels


def _cluster_panels(scenario: Scenario) -> fl.Content | None:
    """The cluster label and phase as state transitions, the distance to the centroid as
    a plot; ``None`` without a cluster model (no ``/crm/state``)."""
    if not any(spec.type == "crm" for spec in scenario.all_models.values()):
        return None
    states = fl.StateTransitionsPanel(title="cluster label and phase",
                                      config=fl.StateTransitionsConfig(paths=[
                                          fl.StateTransitionsSeries(value="/crm/state.label",
                                                                    label="cluster"),
                                          fl.StateTransitionsSeries(value="/crm/state.phase",
                                                                    label="phase")],
                                          is_synced=True, show_legend=True))
    distance = _plot("cluster: label and distance to its centroid", [
        fl.PlotSeries(value="/crm/state.label", label="label", line_interpolation="step"),
        fl.PlotSeries(value="/crm/state.distance", label="distance (normalised)",
                      y_axis_id="distance")])
    distance.config.secondary_axes = [fl.PlotSecondaryAxis(id="distance",
                                                           label="distance")]
    return _column(states, distance)


def _controller_panels(scenario: Scenario, io: PlantIO) -> list[fl.Content]:
    """Per controller: measured, first predicted step and target of each feature; the
    MPC's input against the plant input."""
    tabs: list[fl.Content] = []
    for name, spec in scenario.all_controllers.items():
        topic = controller_topic(name)
        model = scenario.all_models[spec.model]
        plots: list[fl.Content] = []
        for index, feature in enumerate(model.features):
            plant, column = resolve_variable(feature, io, 1)
            output = io[plant][1][column]
            plots.append(_plot(f"{name}: {feature}", [
                fl.PlotSeries(value=plant_path(plant, "outputs", output),
                              label=f"{feature} measured", color=MEASURED),
                fl.PlotSeries(value=f"{topic}.predicted_next[{index}]",
                              label=f"{feature} predicted (next sample)", color=PREDICTED,
                              line_style="dashed"),
                fl.PlotSeries(value=f"{topic}.target.point[{index}]",
                              label=f"{feature} target", color=TARGET,
                              line_style="dotted", line_interpolation="step")]))
        inputs: list[fl.PlotSeries] = []
        for index, variable in enumerate(model.inputs):
            plant, column = resolve_variable(variable, io, 0)
            inputs += [fl.PlotSeries(value=f"{topic}.u[{index}]", label=f"{variable} (MPC)",
                                     color=PREDICTED, line_interpolation="step"),
                       fl.PlotSeries(value=plant_path(plant, "inputs", io[plant][0][column]),
                                     label=f"{variable} applied", color=MEASURED,
                                     line_interpolation="step")]
        if inputs:
            plots.append(_plot(f"{name}: input", inputs))
        tabs.append(_column(*plots))
    return tabs


def build_layout(scenario: Scenario, io: PlantIO) -> fl.Layout:
    """The `foxglove.layouts.Layout` of `foxglove_layout`."""
    events = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/events"))
    plants = _plant_panels(scenario, io)
    clusters = _cluster_panels(scenario)
    bottom = _row(*([clusters] if clusters is not None else []), events)
    run = _column(_row(*plants), bottom, proportions=[3.0, 2.0])
    tabs = [fl.TabItem(title="Run", content=run)]
    controllers = _controller_panels(scenario, io)
    for name, content in zip(scenario.all_controllers, controllers, strict=True):
        title = "Control" if len(controllers) == 1 else f"Control: {name}"
        tabs.append(fl.TabItem(title=title, content=content))
    info = _row(fl.RawMessagesPanel(title="summary (/metrics)",
                                    config=fl.RawMessagesConfig(topic_path="/metrics",
                                                                expansion="all")),
                fl.RawMessagesPanel(title="run configuration (/run/config)",
                                    config=fl.RawMessagesConfig(topic_path="/run/config")))
    tabs.append(fl.TabItem(title="Run info", content=info))
    return fl.Layout(content=fl.TabContainer(tabs=tabs, selected_tab_index=0))


def foxglove_layout(scenario: Scenario, io: PlantIO | None = None) -> str:
    """The Foxglove layout of ``scenario``'s log as JSON text (indented, one newline at the
    end), for *Layouts → Import from file*.  ``io`` gives each plant's inputs and outputs
    (default: `plant_io`, which reads the FMUs); with it the function is pure."""
    if io is None:
        io = plant_io(scenario)
    layout = build_layout(scenario, io)
    return json.dumps(json.loads(layout.to_json()), indent=2, ensure_ascii=False) + "\n"


def message_paths(layout: Mapping[str, object]) -> list[str]:
    """Every message path a layout's panels name (plot and state-transition series, the
    image, log and raw-message topics), from the layout's JSON data."""
    found: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            if node.get("type") == "panel":
                config = node.get("config", {})
                found.extend(series["value"] for series in config.get("paths", []))
                for key in ("topicToRender", "topicPath"):
                    if key in config:
                        found.append(config[key])
                if "imageMode" in config and "imageTopic" in config["imageMode"]:
                    found.append(config["imageMode"]["imageTopic"])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(layout)
    return found
