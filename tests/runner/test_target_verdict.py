"""A run tells the target's feasibility verdict before control starts (issue 26): one line on
stderr, an event in the log, the summary and ``/metrics``; ``replay`` shows the logged
verdict and recomputes the distances to the requested and the admissible target."""

from __future__ import annotations

from pathlib import Path

from crm_cosim.recording.reader import read_log
from crm_cosim.runner.replay import load_replay, replay_summary
from crm_cosim.runner.summary import format_summary
from tests.runner.conftest import FIXED_POINT, SHORT, cli, overrides

OFF_ATTRACTOR = "controller.target={kind = 'point', point = [-15.58, -4.42, 25.41]}"


def test_the_verdict_is_printed_logged_summarised_and_replayed(tmp_path: Path) -> None:
    log = tmp_path / "off.mcap"
    result = cli("run", str(FIXED_POINT), "--output", str(log),
                 *overrides(*SHORT, OFF_ATTRACTOR, "controller.R_u=1e-4"))
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines()
             if line.startswith("crm-cosim: point target:")]
    assert len(lines) == 1, result.stderr
    assert "nearest admissible steady state" in lines[0]
    assert lines[0].endswith('the controller holds it (hold = "admissible")')
    assert "feasibility verdict" in result.stdout and "distance to admissible" in result.stdout

    recorded = read_log(log)
    events = [e for e in recorded.events if e.details.get("kind") == "target_verdict"]
    assert len(events) == 1 and events[0].level == "info" and events[0].phase == "control"
    assert f"crm-cosim: {events[0].message}" == lines[0]
    control = recorded.metrics["controllers"]["controller"]
    verdict = control["verdict"]
    assert verdict["feasible"] is True and verdict["hold"] == "admissible"
    assert verdict["line"] == events[0].message
    assert verdict["requested"] == [-15.58, -4.42, 25.41]
    assert 4.0 < verdict["distance"] < 6.5  # the short run's K = 6 model
    assert control["final_distance_requested"] > control["final_distance_admissible"]
    assert control["final_distance"] == control["final_distance_admissible"]

    replayed = replay_summary(load_replay(log)).controllers["controller"]
    assert replayed["verdict"] == verdict
    for key in ("final_distance_requested", "final_distance_admissible",
                "mean_distance_last_2s_requested", "mean_distance_last_2s_admissible"):
        assert replayed[key] == control[key], key
    text = format_summary(replay_summary(load_replay(log)))
    assert verdict["line"].split(";")[0] in " ".join(text.split())


def test_quiet_silences_the_line_and_requested_tracks_the_point(tmp_path: Path) -> None:
    result = cli("run", str(FIXED_POINT), "--no-record", "--quiet", *overrides(
        *SHORT, "controller.target={kind = 'point', point = [-15.58, -4.42, 25.41], "
                "hold = 'requested'}"))
    assert result.returncode == 0, result.stderr
    assert "crm-cosim: point target" not in result.stderr
    assert 'the controller tracks the point as requested (hold = "requested")' in \
        " ".join(result.stdout.split())
