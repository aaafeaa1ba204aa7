"""Replay internals on the shared short run: the refit comparison can tell a difference."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from crm_cosim.runner.replay import compare_with_log, load_replay, refit, replay_summary
from tests.runner.conftest import ShortRun


def test_refit_comparison_detects_a_changed_coefficient(short_run: ShortRun) -> None:
    replay = load_replay(short_run.log)
    record = replay.log.models["model"]
    refitted = refit(replay, "model")
    identical, largest, compared = compare_with_log(record, refitted)
    assert identical and largest == 0.0 and compared == 11
    tampered = copy.deepcopy(record)
    tampered["coefficients"][0][0] += 1e-12
    identical, largest, _ = compare_with_log(tampered, refitted)
    assert not identical and 0 < largest < 1e-11


def test_replayed_summary_uses_the_logged_model(short_run: ShortRun) -> None:
    replay = load_replay(short_run.log)
    assert replay.rebuilt_by == {"model": "rebuilt from its logged record"}
    model = replay.models["model"]
    np.testing.assert_array_equal(model.centroids_, replay.log.models["model"]["centroids"])
    summary = replay_summary(replay)
    assert summary.models["model"]["K"] == 6
    assert summary.controllers["controller"]["solver"]["solves"] == 50
    assert replay.analysis["model"]["transition_matrix"]


def test_control_figure_names_the_inputs(tmp_path, monkeypatch) -> None:
    """The control figure labels the input axis with the FMU's input names, not "u"."""
    from matplotlib.figure import Figure

    from crm_cosim.runner.plots import write_plots

    labels: dict[str, list[str]] = {}

    def keep_labels(fig, path, **kwargs):
        labels[Path(path).name] = [ax.get_ylabel() for ax in fig.axes]
        Path(path).write_bytes(b"")

    monkeypatch.setattr(Figure, "savefig", keep_labels)
    t = np.linspace(0.0, 1.0, 11)
    control = {"t": t, "X": np.zeros((11, 2)), "U": np.zeros((11, 2)),
               "features": ["C_L", "C_D"], "inputs": ["jet", "flap"]}
    write_plots(tmp_path, models={}, data={}, analysis={}, controls={"controller": control})
    assert labels["controller_control.png"] == ["C_L", "C_D", "jet, flap"]
