"""Runs that fail part-way (a foreign FMU raising, refusing a step or producing NaN), runs
whose numbers go bad without failing (warnings, solver failures), and output paths that
cannot be written."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from mcap.reader import make_reader

from crm_cosim.recording import read_log
from tests.e2e.conftest import (
    FIXED_POINT,
    SHORT,
    check_log,
    cli,
    log_events,
    no_traceback,
    one_error_line,
    sets,
)

#: (mode, fail_at) → parts of the error line; 0.5 s is in training, 3.5 s in control
MID_RUN = {
    "raises in training": (1, 0.5, ["plant 'lag': fmi2DoStep returned fatal at t=0.49"]),
    "raises in control": (1, 3.5, ["plant 'lag': fmi2DoStep returned fatal at t=3.49"]),
    "refuses a step in control": (2, 3.5, ["plant 'lag': fmi2DoStep returned discard at "
                                           "t=3.49", "the step to t=3.5 is refused"]),
    "NaN in training": (3, 0.5, ["plant 'lag': output 'y' is nan at t=0.5"]),
}


def test_a_silent_discard_is_the_fmus_request_to_end_the_run(crashy_dir: Path,
                                                            tmp_path: Path) -> None:
    """A discarded step with fmi2Terminated true and no error message is how an FMI 2
    Co-Simulation FMU asks for the end (PythonFMU reports every refused step so): the run
    completes there, as FMPy's simulate_fmu stops there."""
    log = tmp_path / "ended.mcap"
    result = cli("run", "crashy.toml", "--quiet", "--output", log,
                 *sets("plants.lag.parameters.mode=6", "plants.lag.parameters.fail_at=3.5"),
                 cwd=crashy_dir)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    # (the summary wraps long values at 100 columns)
    assert "plant 'lag' at t = 3.49 s: the FMU requested termination" \
        in " ".join(result.stdout.split())
    check_log(log, "completed")


@pytest.mark.parametrize("case", list(MID_RUN))
def test_fmu_failing_mid_run_exits_1_with_a_finished_log(case: str, crashy_dir: Path,
                                                         tmp_path: Path) -> None:
    mode, fail_at, parts = MID_RUN[case]
    log = tmp_path / "failed.mcap"
    result = cli("run", "crashy.toml", "--quiet", "--output", log,
                 *sets(f"plants.lag.parameters.mode={mode}",
                       f"plants.lag.parameters.fail_at={fail_at}"), cwd=crashy_dir)
    # exactly 1: a segfault while freeing the failed FMU at exit was 139
    one_error_line(result, 1, *parts)
    events = check_log(log, "failed", *parts)
    fitted = any(e["details"].get("kind") == "model_fit" for e in events)
    assert fitted == (fail_at > 3.0)  # NaN in training never reaches the fit


def test_a_crash_in_the_first_steps_leaves_a_log_that_names_the_run(crashy_dir: Path,
                                                                      tmp_path: Path) -> None:
    """The FMU, loaded into the run's process (``isolation = "none"``), aborts it at
    t = 0.5 (step 0.001: 500 steps, far less than a chunk): the header, the schemas, the
    channels and /run/config are on disk already.  (Isolated, the default for an FMU file,
    the run ends in one line instead: tests/e2e/test_isolation.py.)"""
    log = tmp_path / "aborted.mcap"
    result = cli("run", "crashy.toml", "--quiet", "--output", log,
                 *sets("step_size=0.001", "plants.lag.isolation=none",
                       "plants.lag.parameters.mode=5",
                       "plants.lag.parameters.fail_at=0.5"), cwd=crashy_dir)
    assert result.returncode == -signal.SIGABRT, (result.returncode, result.stderr)
    assert log.stat().st_size > 0
    recovered = read_log(log)
    assert recovered.truncated and recovered.status == "truncated"
    assert recovered.config["scenario"]["name"] == "crashy"
    assert recovered.config["scenario"]["plants"][0]["parameters"]["mode"] == 5
    assert recovered.config["scenario"]["plants"][0]["isolation"] == "none"
    assert recovered.plants["lag"].t.tolist() == [0.0]  # the initial state
    replay = cli("replay", log)
    no_traceback(replay.stdout, replay.stderr)
    assert replay.stdout.startswith("scenario crashy: "), (replay.stdout, replay.stderr)


def test_huge_outputs_complete_with_warnings_in_the_log_not_on_stderr(
        crashy_dir: Path, tmp_path: Path) -> None:
    """1e200 outputs in control: numpy overflows and the solver fails on every sample; the
    run completes, the warnings and fallbacks are events, stderr stays empty."""
    log = tmp_path / "huge.mcap"
    result = cli("run", "crashy.toml", "--quiet", "--output", log,
                 *sets("plants.lag.parameters.mode=4", "plants.lag.parameters.fail_at=3.5",
                       'controller.solver="ipopt"'), cwd=crashy_dir)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0 and result.stderr == "", (result.returncode, result.stderr)
    events = check_log(log, "completed")
    python = [e for e in events if e["details"].get("kind") == "python_warning"]
    assert python and all("overflow" in e["message"] for e in python)
    fallbacks = [e for e in events if "fallback" in e["details"]]
    assert fallbacks and any("CasADi" in e["details"]["solver_messages"] for e in fallbacks)
    solves = next(line for line in result.stdout.splitlines() if "solves (failures" in line)
    assert solves.split()[-2] != "(0/0)", solves


def test_solver_that_cannot_converge_falls_back_and_exits_0(crashy_dir: Path,
                                                            tmp_path: Path) -> None:
    log = tmp_path / "solver.mcap"
    result = cli("run", "crashy.toml", "--quiet", "--output", log, *sets("controller.max_iter=1"),
                 cwd=crashy_dir)
    assert result.returncode == 0 and result.stderr == "", (result.returncode, result.stderr)
    solves = next(line for line in result.stdout.splitlines() if "solves (failures" in line)
    assert solves.split()[-2:] == ["50", "(50/50)"], solves
    events = check_log(log, "completed")
    assert sum(e["message"].startswith("MPC solve failed") for e in events) == 50


def test_log_that_cannot_be_written_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    one_error_line(cli("run", FIXED_POINT, "--quiet", "--output", tmp_path / "afile" / "x.mcap",
                       *sets(*SHORT)), 1,
                   f"cannot create log file {tmp_path / 'afile' / 'x.mcap'}: "
                   f"{tmp_path / 'afile'} is a file, not a directory")
    one_error_line(cli("run", FIXED_POINT, "--quiet", "--output", tmp_path, *sets(*SHORT)), 1,
                   f"cannot create log file {tmp_path}: Is a directory")


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_log_write_failing_mid_run_is_one_line() -> None:
    one_error_line(cli("run", FIXED_POINT, "--quiet", "--output", "/dev/full", *sets(*SHORT)), 1,
                   "writing log file /dev/full failed: No space left on device")


def test_plots_into_a_file_fails_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    log = tmp_path / "x.mcap"
    for target, message in ((tmp_path / "afile", "not a directory (a file of that name "
                             "exists)"),
                            (tmp_path / "afile" / "sub", "cannot create the directory: "
                             "Not a directory")):
        one_error_line(cli("run", FIXED_POINT, "--quiet", "--output", log, "--plots", target,
                           *sets(*SHORT)), 2, f"--plots {target}: {message}")
        assert not log.exists()


def test_replay_outputs_into_a_file_fail_before_the_work(lorenz_log: Path,
                                                         tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    for option in ("--plots", "--export-csv", "--export-images"):
        one_error_line(cli("replay", lorenz_log, option, tmp_path / "afile"), 2,
                       f"{option} {tmp_path / 'afile'}: not a directory")


def test_lorenz_log_fixture_is_a_complete_run(lorenz_log: Path) -> None:
    summary, events = log_events(lorenz_log)
    assert summary is not None
    with open(lorenz_log, "rb") as stream:
        metrics = [json.loads(m.data) for _, _, m in
                   make_reader(stream).iter_messages(topics=["/metrics"])]
    assert metrics[-1]["status"] == "completed"
