"""End to end through the CLI: run, log channel by channel, replay, refit, CSV, Ctrl-C,
failures."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from crm_cosim.cosim.replay_plant import ReplayPlant
from crm_cosim.recording import read_log
from tests.runner.conftest import FIXED_POINT, ROOT, SHORT, ShortRun, cli, overrides
from tests.runner.logcheck import check_log

STEPS = 3500  # (2 + 1 + 0.5) s at 0.001 s
SOLVES = 50  # 0.5 s at period = 0.01 s


def summary_lines(stdout: str) -> list[str]:
    """The summary table (its leading lines) without the wall time, which differs."""
    table = []
    for line in stdout.splitlines():
        if not line.startswith(("scenario ", "  ")):
            break
        table.append(line)
    assert len(table) > 10
    return [line for line in table if "wall time" not in line]


def test_run_prints_the_summary(short_run: ShortRun) -> None:
    out = short_run.result.stdout
    assert out.startswith("scenario lorenz_fixed_point: completed, 3.5 s simulated")
    for item in ("clusters K", "library terms (all → kept)", "test: prediction NRMSE",
                 "valid prediction time", "time to target", "Kaiser's J", "effort",
                 "residence", "solve time median / p99", "wall time",
                 "time to stay within 1.0", "unforced: residence", "unforced: Kaiser's J",
                 "test: NRMSE 0.1 s ahead (controller horizon)  x "):
        assert item in out, item
    assert "lobe switches" not in out  # a fixed-point target has no lobes
    assert f"log: {short_run.log}" in out
    assert short_run.result.stderr == ""  # no progress bars when not a terminal


def test_log_is_complete_channel_by_channel(short_run: ShortRun) -> None:
    with open(short_run.log, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {"/run/config", "/run/phase", "/events", "/plant/lorenz",
                          "/model", "/crm/state", "/mpc", "/metrics"}
        counts = {summary.channels[i].topic: n
                  for i, n in summary.statistics.channel_message_counts.items()}
        assert counts["/plant/lorenz"] == STEPS + 1  # the initial state and every step
        assert counts["/mpc"] == SOLVES
        assert counts["/crm/state"] == STEPS + 1  # training samples written after the fit
        assert counts["/model"] == counts["/metrics"] == counts["/run/config"] == 1
        assert counts["/run/phase"] == 6
        assert summary.statistics.message_count == sum(counts.values())
        assert len(summary.chunk_indexes) >= 1
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            json.loads(schema.data)
        plant = [json.loads(m.data) for _, _, m in
                 reader.iter_messages(topics=["/plant/lorenz"])]
        mpc = [(m.log_time, json.loads(m.data)) for _, _, m in
               reader.iter_messages(topics=["/mpc"])]
    assert plant[0] == {"t": 0.0, "inputs": {"u": 0.0},
                        "outputs": {"x": -8.0, "y": 8.0, "z": 27.0}}
    assert set(mpc[0][1]) >= {"u", "planned", "predicted", "cost", "status", "iterations",
                              "solve_time", "target"}
    assert mpc[0][0] == 3_000_000_000 and mpc[-1][0] == 3_490_000_000

    log = read_log(short_run.log)
    assert not log.truncated and log.status == "completed"
    assert [p.name for p in log.phases] == ["train", "test", "control"]
    assert log.config["versions"]["crm_cosim"] and log.config["seeds"] == {"random_state": 0,
                                                                           "excitation": 0}
    assert log.model["n_clusters"] == 6 and log.model["type"] == "crm"
    assert len(log.model["centroids"]) == 6 and log.model["analysis"]["transition_matrix"]
    assert log.model["k_selection"]["K"] == list(range(2, 9))
    assert all(0 < r < 1 for r in log.model["k_selection"]["ratio"])
    state = log.crm_state
    assert state["coefficients"].shape == (STEPS + 1, 3, 6)
    assert set(state["phase"]) == {"train", "test", "control"}
    np.testing.assert_array_equal(state["t"], log.plants["lorenz"].t)
    messages = [e.message for e in log.events]
    assert any("fitted" in m for m in messages)
    assert log.metrics["status"] == "completed"


def test_replay_prints_the_same_summary_and_refit_reproduces_the_model(
        short_run: ShortRun, tmp_path: Path) -> None:
    result = cli("replay", str(short_run.log), "--refit", "--export-csv", str(tmp_path),
                 "--plots", str(tmp_path / "plots"))
    assert result.returncode == 0, result.stderr
    assert summary_lines(result.stdout) == summary_lines(short_run.result.stdout)
    assert "refit of the model: reproduces the logged model exactly" in result.stdout
    assert "cluster analysis of the model (recomputed from the log)" in result.stdout
    figures = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert figures == sorted(["controller_control.png"] + [
        f"model_{name}.png" for name in ("clusters", "k_selection", "train_prediction",
                                         "test_prediction", "coefficients", "transitions",
                                         "residence_betweenness")])
    assert all((tmp_path / "plots" / name).stat().st_size > 10_000 for name in figures)

    plant = ReplayPlant(tmp_path / "lorenz.csv", outputs=["x", "y", "z"])
    plant.initialize(0.0)
    np.testing.assert_array_equal(plant.outputs, [-8.0, 8.0, 27.0])
    logged = read_log(short_run.log).plants["lorenz"]
    plant.step(0.0, 1.5)
    np.testing.assert_allclose(plant.outputs, logged.outputs[1500], rtol=0, atol=1e-12)


def test_replay_of_a_truncated_log_reads_as_far_as_it_goes(short_run: ShortRun,
                                                            tmp_path: Path) -> None:
    data = short_run.log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = cli("replay", str(cut))
    assert result.returncode == 0, result.stderr
    warning = [line for line in result.stderr.splitlines() if "truncated" in line]
    assert len(warning) == 1 and "cut.mcap is truncated" in warning[0]
    assert "messages up to t = " in warning[0]
    assert result.stdout.startswith("scenario lorenz_fixed_point: truncated")


def test_ctrl_c_finishes_the_log_and_exits_130(tmp_path: Path) -> None:
    log = tmp_path / "interrupted.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        [sys.executable, "-m", "crm_cosim", "run", str(FIXED_POINT), "--output", str(log),
         "--quiet", *overrides("phases.train.duration=1000", "model.n_clusters=4")],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while (not log.exists() or log.stat().st_size < 300_000) and time.monotonic() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith("crm-cosim: error: run stopped on "
                                                       "request at t=")
    with open(log, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 1000
    check_log(log)
    recovered = read_log(log)
    assert not recovered.truncated and recovered.status == "interrupted"
    assert recovered.plants["lorenz"].t.size > 1000
    assert recovered.metrics["status"] == "interrupted"
    assert "interrupted" in stdout


def test_failing_plant_exits_1_with_one_line_and_a_readable_log(tmp_path: Path) -> None:
    log = tmp_path / "failed.mcap"
    result = cli("run", str(FIXED_POINT), "--output", str(log), "--quiet",
                 *overrides(*SHORT, "plants[0].parameters.rho=1e150"))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("crm-cosim: error: plant 'lorenz': fmi2DoStep returned error "
                               "at t=0")
    assert "non-finite" in lines[0]
    check_log(log)
    recovered = read_log(log)
    assert not recovered.truncated and recovered.status == "failed"
    assert any("fmi2DoStep returned error" in e.message for e in recovered.errors())
    assert recovered.metrics["status"] == "failed" and "fmi2DoStep" in recovered.metrics["error"]
    assert recovered.plants["lorenz"].t.size >= 1


def test_bad_scenario_exits_2(tmp_path: Path) -> None:
    result = cli("run", str(FIXED_POINT), "--set", "controller.period=0.0015")
    assert result.returncode == 2
    assert result.stderr.strip() == (f"crm-cosim: error: {FIXED_POINT}: controller.period: "
                                     "expected a multiple of step_size = 0.001, got 0.0015")


def test_validate_command() -> None:
    result = cli("validate", str(FIXED_POINT))
    assert result.returncode == 0
    assert "ok — 1 plant(s), 3 phase(s), 25 s simulated" in result.stdout


def test_target_cluster_the_model_lacks_exits_2_after_the_fit(tmp_path: Path) -> None:
    log = tmp_path / "bad_target.mcap"
    result = cli("run", str(FIXED_POINT), "--output", str(log), "--quiet",
                 *overrides(*SHORT, "controller.target={kind='cluster', cluster=12}",
                            "phases.test.duration=0.1"))
    assert result.returncode == 2
    assert result.stderr.strip() == (f"crm-cosim: error: {FIXED_POINT}: controller.target: "
                                     "unknown target cluster 12: the model has clusters 0..5")
    recovered = read_log(log)
    assert recovered.status == "failed" and recovered.model["n_clusters"] == 6


def test_compare_models_runs_three_controllers_and_replays(tmp_path: Path) -> None:
    path = ROOT / "scenarios" / "lorenz_compare_models.toml"
    log = tmp_path / "compare.mcap"
    short = ["phases.train.duration=2.0", "phases.test.duration=0.5",
             "phases.control.duration=0.2", "models.crm.n_clusters=4", "models.crm.n_init=1",
             "models.crm.k_selection=false"]
    result = cli("run", str(path), "--output", str(log), "--quiet", *overrides(*short))
    assert result.returncode == 0, result.stderr
    for name in ("crm", "sindyc", "dmdc"):
        assert f"control {name}" in result.stdout and f"model {name} ({name})" in result.stdout
    check_log(log)  # every message of the three /mpc/<name> channels against its schema
    recovered = read_log(log)
    assert {"/mpc/crm", "/mpc/sindyc", "/mpc/dmdc"} <= set(recovered.topics)
    assert all(len(recovered.records[f"/mpc/{n}"]) == 20 for n in ("crm", "sindyc", "dmdc"))
    assert set(recovered.models) == {"crm", "sindyc", "dmdc"}
    assert set(recovered.plants) == {"lorenz_crm", "lorenz_sindyc", "lorenz_dmdc"}
    train = slice(0, 2001)  # identical excitation: identical training data in every copy
    np.testing.assert_array_equal(recovered.plants["lorenz_crm"].outputs[train],
                                  recovered.plants["lorenz_dmdc"].outputs[train])
    replay = cli("replay", str(log), "--refit")
    assert replay.returncode == 0, replay.stderr
    assert summary_lines(replay.stdout) == summary_lines(result.stdout)
    for name in ("crm", "sindyc", "dmdc"):  # every model type is rebuilt from its record
        assert f"model {name}: rebuilt from its logged record" in replay.stdout
    for name in ("crm", "sindyc", "dmdc"):
        assert f"refit of model {name}: reproduces the logged model exactly" in replay.stdout


def test_no_record_writes_no_log(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "crm_cosim", "run", str(FIXED_POINT), "--no-record",
         "--quiet", *overrides("phases.train.duration=1.0", "phases.test.duration=0.1",
                               "phases.control.duration=0.1", "model.n_clusters=3",
                               "model.k_selection=false", "log='" + str(tmp_path) + "/x.mcap'")],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
        timeout=120)
    assert result.returncode == 0, result.stderr
    assert "log:" not in result.stdout and not list(tmp_path.iterdir())


def test_every_command_and_argument_has_help() -> None:
    """``crm-cosim <command> --help`` explains every argument (validate had none)."""
    import argparse

    from crm_cosim.cli import _build_parser

    def parsers(parser: argparse.ArgumentParser):
        yield parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    yield from parsers(child)

    missing = [f"{parser.prog} {action.dest}" for parser in parsers(_build_parser())
               for action in parser._actions
               if not isinstance(action, argparse._SubParsersAction | argparse._HelpAction)
               and not action.help]
    assert missing == []
