"""Ctrl-C at every stage of a run, and replay of logs that are missing, not MCAP, empty,
truncated or damaged."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from crm_cosim.recording import read_log
from tests.e2e.conftest import (
    FIXED_POINT,
    check_log,
    check_one_line,
    cli,
    no_traceback,
    popen,
    sets,
)

BASE = ["model.n_clusters=6", "model.n_init=2", "model.k_range=[2, 8]"]


def _size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


def _wait(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.05)


def _wait_until_quiet(log: Path, quiet_for: float) -> None:
    """Until the log has data and has not grown for ``quiet_for`` s (a fit is running)."""
    state = {"size": -1, "since": time.monotonic()}

    def quiet() -> bool:
        size = _size(log)
        if size != state["size"]:
            state.update(size=size, since=time.monotonic())
        return size > 0 and time.monotonic() - state["since"] >= quiet_for

    _wait(quiet)


def _interrupt(log: Path, overrides: list[str], when, presses: int = 1) -> tuple[int, str, str]:
    process = popen("run", FIXED_POINT, "--output", log, "--quiet", *sets(*overrides))
    try:
        when()
        for _ in range(presses):
            process.send_signal(signal.SIGINT)
            time.sleep(0.02)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    return process.returncode, stdout, stderr


def _check_interrupted(log: Path, code: int, stdout: str, stderr: str, *parts: str) -> None:
    check_one_line(code, stdout, stderr, 130, *parts)
    check_log(log, "interrupted")
    assert read_log(log).status == "interrupted"
    assert "interrupted" in stdout.splitlines()[0]  # the summary so far


def test_ctrl_c_during_training(tmp_path: Path) -> None:
    log = tmp_path / "train.mcap"
    code, out, err = _interrupt(log, [*BASE, "phases.train.duration=1000"],
                                lambda: _wait(lambda: _size(log) > 300_000))
    _check_interrupted(log, code, out, err, "in phase 'train'")


def test_ctrl_c_during_the_fit_stops_it_at_once(tmp_path: Path) -> None:
    log = tmp_path / "fit.mcap"
    slow_fit = ["phases.train.duration=3", "model.n_clusters=20", "model.n_init=400",
                "model.k_range=[2, 30]"]
    started = time.monotonic()
    code, out, err = _interrupt(log, slow_fit, lambda: _wait_until_quiet(log, 1.5))
    _check_interrupted(log, code, out, err, "interrupted by the user at t=3 while fitting "
                       "model 'model'")
    assert time.monotonic() - started < 30


def test_ctrl_c_during_control_and_a_burst_of_them(tmp_path: Path, lorenz_log: Path) -> None:
    """One Ctrl-C stops at the next step; ten in 0.2 s also hit the stop itself and the
    finishing of the log: still one line, exit 130 and a finished log."""
    # lorenz_log is the same run with 0.5 s of control: once this log is well past its
    # size, the run is in control
    in_control_size = _size(lorenz_log) + 100_000
    for presses in (1, 10):
        log = tmp_path / f"control{presses}.mcap"
        control = [*BASE, "phases.train.duration=2", "phases.test.duration=1",
                   "phases.control.duration=1000"]

        def in_control(log: Path = log) -> None:
            _wait(lambda: _size(log) > in_control_size)

        code, out, err = _interrupt(log, control, in_control, presses)
        _check_interrupted(log, code, out, err, "in phase 'control'")
        assert read_log(log).mpc["t"].size > 10


def test_a_log_killed_in_control_keeps_its_control_summary(tmp_path: Path,
                                                           lorenz_log: Path) -> None:
    """kill -9 in the control phase: replay summarises the open phase up to the last
    sample, says that it was cut, and draws the controller's figure."""
    log = tmp_path / "killed.mcap"
    control = [*BASE, "phases.train.duration=2", "phases.test.duration=1",
               "phases.control.duration=1000"]
    process = popen("run", FIXED_POINT, "--output", log, "--quiet", *sets(*control))
    try:
        _wait(lambda: _size(log) > _size(lorenz_log) + 300_000)
    finally:
        process.kill()
        process.communicate(timeout=60)
    recovered = read_log(log)
    assert recovered.status == "truncated" and recovered.mpc["t"].size > 100
    figures = tmp_path / "figures"
    result = cli("replay", log, "--plots", figures)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    cut = next(line for line in result.stdout.splitlines() if "log cut in this phase" in line)
    assert cut.split()[:2] == ["control", "log"]  # the default controller: "control"
    t_cut = float(cut.split("summarised up to t = ")[1].split()[0])
    assert t_cut == pytest.approx(recovered.plants["lorenz"].t[-1], abs=0.01)
    for row in ("time to target", "Kaiser's J", "solves (failures/fallbacks)"):
        assert row in result.stdout, row
    assert (figures / "controller_control.png").exists()


# ------------------------------------------------------------------------- replay
def test_replay_of_files_that_are_not_logs(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for path, parts in ((tmp_path / "missing.mcap", ["log file not found: "]),
                        (text, [f"log {text} is not an MCAP file (bad magic bytes)"]),
                        (empty, [f"log {empty} is empty (0 bytes)"]),
                        (tmp_path, [f"cannot read log {tmp_path}: Is a directory"])):
        result = cli("replay", path)
        check_one_line(result.returncode, result.stdout, result.stderr, 2, *parts)


@pytest.mark.parametrize("fraction", [0.5, 0.9, -1])
def test_replay_of_a_truncated_log_reads_up_to_the_cut(lorenz_log: Path, tmp_path: Path,
                                                       fraction: float) -> None:
    data = lorenz_log.read_bytes()
    size = len(data) - 1 if fraction == -1 else int(len(data) * fraction)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:size])
    result = cli("replay", cut)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("crm-cosim: warning: log cut.mcap is "
                                                   "truncated: "), lines
    assert "messages up to t = " in lines[0]
    recovered = read_log(cut)
    full = read_log(lorenz_log)
    n = recovered.plants["lorenz"].t.size
    assert 0 < n <= full.plants["lorenz"].t.size
    assert (recovered.plants["lorenz"].outputs == full.plants["lorenz"].outputs[:n]).all()
    assert result.stdout.startswith("scenario lorenz_fixed_point: ")
    simulated = float(result.stdout.split(", ")[1].split(" s simulated")[0])
    assert simulated == pytest.approx(recovered.plants["lorenz"].t[-1], abs=1e-9)


def _first_chunk_end(log: Path) -> int:
    from crm_cosim.recording.reader import _top_level_records

    data = log.read_bytes()
    return next(b for op, _, b in _top_level_records(data, len(data)) if op == 0x06)


@pytest.mark.parametrize("size", [1, 7, 8, 100, -1])
def test_replay_of_a_log_cut_before_its_first_chunk(lorenz_log: Path, tmp_path: Path,
                                                    size: int) -> None:
    size = _first_chunk_end(lorenz_log) - 1 if size == -1 else size
    cut = tmp_path / "early.mcap"
    cut.write_bytes(lorenz_log.read_bytes()[:size])
    result = cli("replay", cut)
    expected = ("truncated inside its header" if size < 8 else
                "no complete record holds the run's configuration")
    line = check_one_line(result.returncode, result.stdout, result.stderr, 2, "early.mcap",
                          expected)
    assert "truncated" in line


def test_the_first_chunk_holds_the_run_configuration(lorenz_log: Path, tmp_path: Path) -> None:
    """The recorder flushes the header and /run/config at once: a log cut right after its
    first chunk (a crash in the first step) still names the scenario."""
    cut = tmp_path / "first.mcap"
    cut.write_bytes(lorenz_log.read_bytes()[:_first_chunk_end(lorenz_log)])
    assert cut.stat().st_size < 10_000
    result = cli("replay", cut)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    assert result.stderr.startswith("crm-cosim: warning: log first.mcap is truncated")
    assert result.stdout.startswith("scenario lorenz_fixed_point: ")
    assert read_log(cut).config["scenario"]["name"] == "lorenz_fixed_point"


def test_replay_of_a_damaged_log(lorenz_log: Path, tmp_path: Path) -> None:
    data = bytearray(lorenz_log.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 40] = bytes(b ^ 0x5A for b in data[middle:middle + 40])
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    result = cli("replay", damaged)
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, lines
    # whether the damage hit messages or a chunk's compressed data, only it is skipped
    assert result.returncode == 0, lines
    assert lines[0].startswith("crm-cosim: warning: log damaged.mcap is damaged: ")


def test_a_damaged_chunk_loses_only_its_own_messages(lorenz_log: Path, tmp_path: Path) -> None:
    from crm_cosim.recording import read_log
    from crm_cosim.recording.reader import _top_level_records

    data = bytearray(lorenz_log.read_bytes())
    chunks = [(a, b) for op, a, b in _top_level_records(bytes(data), len(data)) if op == 0x06]
    assert len(chunks) >= 3
    # the largest chunk before the last (the small ones are the flushes at phase starts)
    start, stop = max(chunks[:-1], key=lambda chunk: chunk[1] - chunk[0])
    inner = start + (stop - start) // 2  # inside the compressed records
    data[inner:inner + 64] = bytes(b ^ 0xA5 for b in data[inner:inner + 64])
    damaged = tmp_path / "chunk.mcap"
    damaged.write_bytes(bytes(data))
    whole, log = read_log(lorenz_log), read_log(damaged)
    assert log.truncated and log.truncation is not None
    assert "is damaged: 1 unreadable record(s) skipped with their messages, the first at " \
        f"byte {start}" in log.truncation
    t_whole, t_read = whole.plants["lorenz"].t, log.plants["lorenz"].t
    assert 0 < len(t_read) < len(t_whole)
    assert t_read[-1] == t_whole[-1]  # the chunks after the damaged one are read
    assert log.metrics == whole.metrics and log.config == whole.config
    result = cli("replay", damaged)
    assert result.returncode == 0 and "Traceback" not in result.stderr
    assert result.stderr.startswith("crm-cosim: warning: log chunk.mcap is damaged: 1 "
                                    "unreadable record(s) skipped")


def test_output_into_a_closed_pipe_stops_quietly(lorenz_log: Path) -> None:
    """``crm-cosim replay LOG | head -0``: no error line, no traceback, exit 141."""
    from tests.e2e.conftest import popen

    process = popen("replay", lorenz_log)
    process.stdout.close()  # the reader is gone before the first line (start-up takes >0.2 s)
    process.wait(timeout=120)
    stderr = process.stderr.read()
    assert process.returncode == 141 and stderr == "", stderr
