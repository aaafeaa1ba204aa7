"""What the log of the shared short run holds, message by message and channel by channel."""

from __future__ import annotations

import re
from importlib import metadata

import jsonschema
import numpy as np
import pytest

from crm_cosim.recording import read_log
from crm_cosim.recording.schemas import infer_schema, to_jsonable
from crm_cosim.runner.replay import load_replay
from crm_cosim.scenario import load_scenario
from tests.runner.conftest import FIXED_POINT, SHORT, ShortRun
from tests.runner.logcheck import check_log

STEPS = 3500


def test_every_message_validates_against_its_channel_schema(short_run: ShortRun) -> None:
    counts = check_log(short_run.log)
    assert counts["/plant/lorenz"] == counts["/crm/state"] == STEPS + 1
    assert counts["/mpc"] == 50 and counts["/model"] == 1


def test_run_config_holds_the_resolved_scenario_versions_and_seeds(short_run: ShortRun
                                                                   ) -> None:
    config = read_log(short_run.log).config
    resolved = load_scenario(FIXED_POINT, overrides=SHORT, check_fmus=False)
    assert config["scenario"] == to_jsonable(resolved.model_dump(mode="json"))
    assert config["scenario"]["phases"][0]["duration"] == 2.0  # the override, applied
    for package in ("fmpy", "casadi", "numpy", "scikit-learn"):
        assert config["versions"][package] == metadata.version(package)
    assert config["versions"]["crm_cosim"] == "0.1.0"
    assert config["seeds"] == {"random_state": 0, "excitation": 0}


def test_model_record_holds_the_whole_model_and_its_analysis(short_run: ShortRun) -> None:
    replay = load_replay(short_run.log)
    record, model = replay.log.model, replay.models["model"]
    for field in ("x_min", "x_range", "u_min", "u_range", "centroids", "coefficients"):
        np.testing.assert_array_equal(record[field], getattr(model, f"{field}_"))
    assert len(record["library_terms"]) == len(record["coefficients"]) == 15
    assert record["n_library_terms"] == (1 + 6 * 3 + 1) * (2 + 6 * 3 + 1) // 2  # p = 2
    curve = record["k_selection"]
    assert curve["K"] == list(range(2, 9)) and len(curve["ratio"]) == len(curve["bic"]) == 7
    analysis = record["analysis"]
    P = np.array(analysis["transition_matrix"])
    assert P.shape == (6, 6)
    np.testing.assert_allclose(P.sum(axis=0)[P.sum(axis=0) > 0], 1.0)  # from j to i
    assert sum(analysis["residence_time"]) == pytest.approx(1.0)
    members = sorted(c for community in analysis["communities"] for c in community)
    assert members == list(range(6))
    assert set(analysis["flippers"]) <= set(range(6))


def test_cluster_state_of_every_sample_matches_the_logged_model(short_run: ShortRun) -> None:
    replay = load_replay(short_run.log)
    model, log = replay.models["model"], replay.log
    X = log.plants["lorenz"].outputs
    state = log.crm_state
    np.testing.assert_array_equal(state["t"], log.plants["lorenz"].t)
    np.testing.assert_array_equal(state["label"], model.assign(X))
    W = np.asarray(model.decompose(X)).reshape(len(X), 3, 6)
    np.testing.assert_allclose(state["coefficients"], W, rtol=1e-6, atol=1e-12)
    Xn = (X - model.x_min_) / model.x_range_
    nearest = np.linalg.norm(Xn - model.centroids_normalized_[state["label"]], axis=1)
    np.testing.assert_allclose(state["distance"], nearest, rtol=1e-6)
    train = state["phase"] == "train"
    assert train.sum() == 2001 and state["t"][train][-1] == 2.0


def test_inferred_schema_accepts_every_item_of_a_list_of_different_tables() -> None:
    config = {"phases": [{"name": "a", "excitation": {"type": "sine", "omega": 1.0}},
                         {"name": "b", "excitation": None, "controller": "c"},
                         {"name": "c", "excitation": {"type": "prbs", "seed": 3}}],
              "weights": [1, 2.5], "unknown": None, "empty": []}
    schema = infer_schema(config)
    jsonschema.validate(config, schema)
    excitation = schema["properties"]["phases"]["items"]["properties"]["excitation"]
    assert excitation["type"] == ["object", "null"]
    assert set(excitation["properties"]) == {"type", "omega", "seed"}
    assert schema["properties"]["weights"]["items"]["type"] == ["number", "null"]
    assert schema["properties"]["unknown"] == {}  # never seen with a value: open
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**config, "phases": [{"name": 3}]}, schema)


def test_automatic_k_is_the_elbow_of_the_logged_curve_and_refits_exactly(tmp_path) -> None:
    from crm_cosim.model.selection import ClusterSelection, pick_n_clusters
    from tests.runner.conftest import cli, overrides

    log = tmp_path / "auto.mcap"
    result = cli("run", str(FIXED_POINT), "--output", str(log), "--quiet",
                 *overrides(*SHORT, "model.n_clusters=auto", "phases.control.duration=0.05"))
    assert result.returncode == 0, result.stderr
    record = read_log(log).model
    curve = record["k_selection"]  # computed with the same n_init = 2 as the choice
    selection = ClusterSelection(curve["K"], curve["ratio"], curve["bic"], [])
    assert record["spec"]["n_clusters"] == "auto"
    assert record["n_clusters"] == pick_n_clusters(selection, rule="elbow")
    assert re.search(rf"clusters K +{record['n_clusters']}\n", result.stdout)
    replay = cli("replay", str(log), "--refit")
    assert "refit of the model: reproduces the logged model exactly" in replay.stdout
