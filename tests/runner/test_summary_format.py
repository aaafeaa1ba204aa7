"""The printed summary means what it says: short row labels (no default names repeated), the
valid prediction time against the phase's real length, a per cent change only where the
baseline's mean is far from zero against its spread, a dominant frequency only for signals
that oscillate, a free run's outputs in full, rows within 100 columns (the value wrapped,
never the label), and ``replay`` saying "refit" only when it refits."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from crm_cosim.runner.records import RunSummary
from crm_cosim.runner.signals import percent_change_is_meaningful, signal_statistics
from crm_cosim.runner.summary import WIDTH, format_summary
from tests.runner.conftest import ROOT, ShortRun, cli


def _model(**test: float) -> dict:
    return {"type": "crm", "K": 4, "library_terms": 20, "library_terms_kept": 10,
            "test": {"test": {"nrmse": 0.1, **test}}}


def _signals(mean: float, std: float, frequency: float, before: tuple[float, float, float]
             ) -> dict:
    now = {"mean": mean, "std": std, "frequency": frequency}
    old = {"mean": before[0], "std": before[1], "frequency": before[2]}
    change = {"mean": mean - old["mean"],
              "mean_percent": 100 * (mean - old["mean"]) / abs(old["mean"]),
              "std_ratio": std / old["std"], "frequency_ratio": math.nan}
    return {"signals": {"outputs": {"y": now}, "inputs": {}, "baseline": "phase test",
                        "change": {"y": change}},
            "baseline_phase": {"phase": "test", "signals": {"outputs": {"y": old},
                                                            "inputs": {}}}}


def _lines(summary: RunSummary) -> list[str]:
    return format_summary(summary, include_wall_time=False).splitlines()


def test_default_names_are_not_repeated_in_the_labels() -> None:
    summary = RunSummary("s", "completed", models={"model": _model(), "sindy": _model()},
                         controllers={"controller": {"target": "point (0, 0)"},
                                      "fast": {"target": "point (1, 1)"}})
    labels = [line[:20].strip() for line in _lines(summary)[1:] if line[:20].strip()]
    assert labels == ["model (crm)", "model sindy (crm)", "control", "control fast"]


def test_the_valid_prediction_time_is_told_against_the_phase_s_length() -> None:
    part = _model(valid_time=5.252, duration=9.999, phase_length=10.0)
    whole = _model(valid_time=9.999, duration=9.999, phase_length=10.0)
    for model, expected in ((part, "5.252 s of the 10 s phase"), (whole, "the whole 10 s phase")):
        text = "\n".join(_lines(RunSummary("s", "completed", models={"model": model})))
        row = next(line for line in text.splitlines() if "valid prediction time" in line)
        assert row.endswith(f"valid prediction time  {expected}"), row
        assert "9.999" not in row


def test_a_percentage_only_where_the_baseline_mean_is_far_from_zero() -> None:
    near_zero = _signals(7.35, 8.0, math.nan, (0.15, 8.0, math.nan))  # the issue's +4886 %
    far = _signals(22.0, 2.0, math.nan, (20.0, 2.5, math.nan))
    rows = {}
    for name, control in (("near", near_zero), ("far", far)):
        text = " ".join(_lines(RunSummary("s", "completed", controllers={"controller": control})))
        rows[name] = " ".join(text.split())
    assert "Δmean +7.2," in rows["near"] and "%" not in rows["near"]
    assert "Δmean +2 (+10.00 %)" in rows["far"]
    assert percent_change_is_meaningful({"mean": 20.0, "std": 2.5})
    assert not percent_change_is_meaningful({"mean": 0.15, "std": 8.0})
    assert not percent_change_is_meaningful({"mean": None, "std": 1.0})  # NaN in a log


def test_a_dominant_frequency_only_for_signals_that_oscillate() -> None:
    t = np.arange(2000) * 0.005  # 10 s
    signals = {"sine": 1.0 + np.sin(2 * np.pi * 1.5 * t), "constant": np.full_like(t, 3.0),
               "nearly_constant": 3.0 + 1e-9 * np.sin(2 * np.pi * 1.5 * t),
               "ramp": 0.5 * t, "one_swing": np.sin(2 * np.pi * 0.1 * t)}
    outputs = np.column_stack(list(signals.values()))
    stats = signal_statistics([(t, outputs, np.zeros((len(t), 0)))], ((), tuple(signals)))
    frequency = {name: figures["frequency"] for name, figures in stats["outputs"].items()}
    assert frequency["sine"] == pytest.approx(1.5, abs=0.01)
    for name in ("constant", "nearly_constant", "ramp", "one_swing"):
        assert math.isnan(frequency[name]), (name, frequency[name])
    held = _signals(1.0, 0.5, math.nan, (1.0, 0.5, math.nan))
    text = "\n".join(_lines(RunSummary("s", "completed", controllers={"controller": held})))
    assert "dominant frequency" not in text
    stopped = _signals(1.0, 0.5, math.nan, (1.0, 0.5, 0.45))  # the control stopped a cycle
    text = "\n".join(_lines(RunSummary("s", "completed", controllers={"controller": stopped})))
    row = next(line for line in text.splitlines() if "dominant frequency" in line)
    assert row.split("frequency", 1)[1].split() == ["no", "oscillation;", "test", "0.45",
                                                    "per", "s"]


def test_a_free_run_shows_each_output_in_full(tmp_path: Path) -> None:
    scenario = tmp_path / "free.toml"
    scenario.write_text('name = "free"\nstep_size = 0.001\n\n[[plants]]\nname = "lorenz"\n'
                        'fmu = "lorenz"\n\n[[phases]]\nname = "run"\nduration = 2.0\n')
    log = tmp_path / "free.mcap"
    result = cli("run", str(scenario), "-o", str(log), "--quiet")
    assert result.returncode == 0, result.stderr
    from crm_cosim.recording import read_log

    plant = read_log(log).plants["lorenz"]
    rows = {re.split(r"\s{2,}", line.strip())[-2]: re.split(r"\s{2,}", line.strip())[-1]
            for line in result.stdout.splitlines() if line.startswith("  ")}
    for j, name in enumerate(plant.output_names):
        values = plant.outputs[1:, j]  # every step's output (not the initial state)
        assert rows[f"{name}: mean ± std"] == f"{values.mean():.4g} ± {values.std():.3g}"
        assert rows[f"{name}: min / max / final"] == \
            f"{values.min():.4g} / {values.max():.4g} / {values[-1]:.4g}"


def test_rows_fit_100_columns_and_wrap_the_value_not_the_label() -> None:
    long_value = " ".join(f"{v:.2f}" for v in np.linspace(0, 1, 40))
    summary = RunSummary("s", "completed", controllers={"controller": {
        "target": "point (0, 0)", "residence": list(np.linspace(0, 1, 40)),
        "unforced": {"residence": list(np.linspace(0, 1, 40))}}})
    lines = _lines(summary)
    assert all(len(line) <= WIDTH for line in lines), max(map(len, lines))
    start = next(i for i, line in enumerate(lines) if "  residence (fraction" in line)
    value_column = lines[start].index("0.00")
    wrapped = [lines[start][value_column:]]
    for line in lines[start + 1:]:
        if line[:value_column].strip():  # the next row
            break
        wrapped.append(line[value_column:])
    assert len(wrapped) > 1 and " ".join(wrapped) == long_value
    assert "residence (fraction per cluster)" in lines[start]  # the label whole


def test_replay_says_refit_only_when_it_refits(short_run: ShortRun, monkeypatch) -> None:
    plain = cli("replay", str(short_run.log))
    assert plain.returncode == 0, plain.stderr
    assert "refit" not in plain.stdout.lower()
    assert "the model: rebuilt from its logged record" in plain.stdout
    refitted = cli("replay", str(short_run.log), "--refit")
    assert "refit of the model: reproduces the logged model exactly" in refitted.stdout

    from crm_cosim.runner import replay as replay_module

    def unusable(message):
        raise ValueError("no record")

    monkeypatch.setattr(replay_module, "logged_model", unusable)
    without = replay_module.load_replay(short_run.log, refit_unlogged=False)
    assert "model" not in without.models
    assert without.rebuilt_by["model"].startswith("no usable model record in the log")
    assert "--refit" in without.rebuilt_by["model"]
    refit = replay_module.load_replay(short_run.log, refit_unlogged=True)
    assert "model" in refit.models
    assert refit.rebuilt_by["model"].startswith("refit from the logged samples")


def test_the_docs_summary_examples_use_the_short_labels() -> None:
    for page in ("scenarios.md", "control.md"):
        text = (ROOT / "docs" / "manual" / page).read_text()
        assert "model model (" not in text and "control controller" not in text, page
