"""The summary's plant signals (mean, std, dominant frequency of every output and input, and
their change against a baseline), checked against numbers computed here from the log's
arrays, in the printed table, ``/metrics`` and replay."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.signal import periodogram

from crm_cosim.recording import read_log
from crm_cosim.runner.replay import load_replay, replay_summary
from crm_cosim.runner.signals import compare_with_baseline, signal_statistics
from crm_cosim.runner.summary import format_summary
from tests.runner.conftest import FIXED_POINT, SHORT


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.scenario import load_scenario

    path = tmp_path_factory.mktemp("signals") / "run.mcap"
    scenario = load_scenario(FIXED_POINT, overrides=[*SHORT, "controller.baseline_phase='test'"])
    return run_scenario(scenario, path, quiet=True), path


def by_hand(log, phase: str) -> dict[str, dict[str, float]]:
    """Mean, std and spectral peak of each plant column over a phase, from the log: every
    step of the phase, t in (start, end], its output and the input applied over it."""
    plant = log.plants["lorenz"]
    (start, end), = [(p.start, p.end) for p in log.phases if p.name == phase]
    index = np.flatnonzero((plant.t > start + 1e-9) & (plant.t <= end + 1e-9))
    columns = {name: plant.outputs[index, j] for j, name in enumerate(plant.output_names)}
    columns |= {name: plant.inputs[index, j] for j, name in enumerate(plant.input_names)}
    result = {}
    for name, x in columns.items():
        if np.ptp(x) == 0:
            peak = math.nan  # constant: no oscillation
        else:
            f, power = periodogram(x, fs=1 / 0.001, window=np.hanning(len(x)), nfft=16 * len(x),
                                   detrend="constant", scaling="spectrum")
            peak = float(f[1:][np.argmax(power[1:])])
            if peak * len(x) * 0.001 < 2:  # fewer than two periods in the window: a trend
                peak = math.nan
        result[name] = {"mean": float(np.mean(x)), "std": float(np.std(x)), "frequency": peak,
                        "samples": len(x)}
    return result


def test_signals_match_the_log_arrays(run):
    result, path = run
    log = read_log(path)
    signals = result.summary.controllers["controller"]["signals"]
    control, test = by_hand(log, "control"), by_hand(log, "test")
    assert signals["plant"] == "lorenz" and signals["samples"] == 500 == control["x"]["samples"]
    assert signals["duration"] == pytest.approx(0.5)
    assert set(signals["outputs"]) == {"x", "y", "z"} and set(signals["inputs"]) == {"u"}
    for group in ("outputs", "inputs"):
        for name, figures in signals[group].items():
            assert figures["mean"] == pytest.approx(control[name]["mean"], rel=1e-12, abs=1e-12)
            assert figures["std"] == pytest.approx(control[name]["std"], rel=1e-10)
            assert figures["frequency"] == pytest.approx(control[name]["frequency"], rel=1e-9,
                                                         nan_ok=True)
    assert signals["baseline"] == "phase test"
    for name, change in signals["change"].items():
        now, before = control[name], test[name]
        assert change["mean"] == pytest.approx(now["mean"] - before["mean"], rel=1e-10)
        assert change["mean_percent"] == pytest.approx(
            100 * (now["mean"] - before["mean"]) / abs(before["mean"]), rel=1e-10)
        assert change["std_ratio"] == pytest.approx(now["std"] / before["std"], rel=1e-10)
    assert set(signals["change"]) == {"x", "y", "z"}  # outputs only


def test_the_unforced_run_is_the_default_baseline(run):
    result, _ = run
    figures = copy.deepcopy(result.summary.controllers["controller"])
    unforced = figures["unforced"]["signals"]
    assert unforced["samples"] == 500
    held = unforced["inputs"]["u"]
    assert (held["mean"], held["std"], held["min"], held["max"], held["final"]) == (0,) * 5
    assert math.isnan(held["frequency"])  # a constant signal has no dominant frequency
    del figures["baseline_phase"]
    compare_with_baseline(figures)
    signals = figures["signals"]
    assert signals["baseline"] == "unforced"
    for name, change in signals["change"].items():
        now, before = signals["outputs"][name], unforced["outputs"][name]
        assert change["std_ratio"] == pytest.approx(now["std"] / before["std"], rel=1e-12)
    # the controlled plant is held at the fixed point, the unforced one is not
    assert signals["change"]["x"]["std_ratio"] < 1.0


def test_table_metrics_and_replay_show_the_same(run):
    result, path = run
    text = format_summary(result.summary, include_wall_time=False)
    x = result.summary.controllers["controller"]["signals"]["outputs"]["x"]
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if "x: mean ± std" in line)
    indent = lines[at].index("x: mean ± std")  # a wrapped value continues further right
    row = " ".join([lines[at], *(line.strip() for line in lines[at + 1:at + 3]
                                 if line[:indent + 1].strip() == "")])
    assert f"{x['mean']:.4g} ± {x['std']:.3g}" in row and "test " in row and "Δmean" in row
    assert all(len(line) <= 100 for line in text.splitlines()), text
    logged = read_log(path).metrics["controllers"]["controller"]
    assert logged["signals"]["outputs"]["x"]["mean"] == x["mean"]
    assert logged["unforced"]["signals"]["outputs"]["z"]["std"] == pytest.approx(
        result.summary.controllers["controller"]["unforced"]["signals"]["outputs"]["z"]
        ["std"], rel=0, abs=0)
    # how the MPC solved ("auto" at n_p = 10: single shooting, not compiled), said by the
    # table, kept in /metrics and shown by the replay
    assert result.summary.controllers["controller"]["solver"]["formulation"] == \
        "single_shooting"
    assert "MPC" in text and "single shooting, CasADi virtual machine" in text
    assert logged["solver"]["compiled"] is False
    replayed = format_summary(replay_summary(load_replay(path)), include_wall_time=False)
    assert replayed == text


def test_signal_statistics_by_hand():
    """Two windows: mean and std over both; the frequency of the longer one only."""
    t1 = np.arange(100) * 0.01
    t2 = 5.0 + np.arange(400) * 0.01
    y1, y2 = np.full(100, 2.0), 1.0 + np.sin(2 * np.pi * 3.0 * t2)
    parts = [(t1, y1[:, None], np.zeros((100, 1))), (t2, y2[:, None], np.ones((400, 1)))]
    stats = signal_statistics(parts, (("u",), ("y",)), "p")
    both = np.concatenate([y1, y2])
    assert stats["samples"] == 500 and stats["duration"] == pytest.approx(5.0)
    assert stats["outputs"]["y"]["mean"] == pytest.approx(both.mean())
    assert stats["outputs"]["y"]["std"] == pytest.approx(both.std())
    assert stats["outputs"]["y"]["frequency"] == pytest.approx(3.0, abs=0.02)
    assert stats["inputs"]["u"]["mean"] == pytest.approx(0.8)
    assert math.isnan(stats["inputs"]["u"]["frequency"])  # constant over the longer window
    assert (stats["outputs"]["y"]["min"], stats["outputs"]["y"]["max"]) == (both.min(),
                                                                          both.max())
    assert stats["outputs"]["y"]["final"] == y2[-1]
    empty = signal_statistics([(np.zeros(0), np.zeros((0, 1)), np.zeros((0, 1)))],
                              (("u",), ("y",)))
    assert math.isnan(empty["outputs"]["y"]["mean"]) and empty["samples"] == 0
