"""End-to-end error handling through the real CLI: helpers and shared FMUs/logs.

Every test runs ``python -m crm_cosim ...`` in a subprocess (this worktree on the path) and
checks what a user sees: the exit code, exactly one ``crm-cosim: error:`` line on stderr,
no traceback, and, where a log was started, that the ``mcap`` package reads it and finds
the error on ``/events``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
FIXED_POINT = ROOT / "scenarios" / "lorenz_fixed_point.toml"

#: a short Lorenz run: 2 s training, 1 s test, 0.5 s control (50 MPC solves), K = 6
SHORT = ["phases.train.duration=2.0", "phases.test.duration=1.0",
         "phases.control.duration=0.5", "model.n_clusters=6", "model.n_init=2",
         "model.k_range=[2, 8]"]


def sets(*items: str) -> list[str]:
    """``--set`` arguments for each item."""
    return [arg for item in items for arg in ("--set", item)]


def cli(*args: str | Path, timeout: float = 120, cwd: Path = ROOT
        ) -> subprocess.CompletedProcess[str]:
    """``python -m crm_cosim ARGS`` in a subprocess, with this worktree on the path."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "crm_cosim", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=timeout)


def popen(*args: str | Path, cwd: Path = ROOT) -> subprocess.Popen[str]:
    """The CLI started in the background (for Ctrl-C tests)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "crm_cosim", *map(str, args)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def no_traceback(stdout: str, stderr: str) -> None:
    assert "Traceback" not in stdout + stderr, stderr


def one_error_line(result: subprocess.CompletedProcess[str], code: int, *parts: str) -> str:
    """Assert exit ``code``, exactly one stderr line ``crm-cosim: error: ...`` holding every
    part, and no traceback; return the line."""
    return check_one_line(result.returncode, result.stdout, result.stderr, code, *parts)


def check_one_line(returncode: int, stdout: str, stderr: str, code: int, *parts: str) -> str:
    no_traceback(stdout, stderr)
    assert returncode == code, (returncode, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    line = lines[0]
    assert line.startswith("crm-cosim: error: "), line
    for part in parts:
        assert part in line, (part, line)
    return line


def log_events(path: Path) -> tuple[Any, list[dict[str, Any]]]:
    """The summary (``mcap`` reader) and every ``/events`` message of a finished log."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        events = [json.loads(message.data)
                  for _, _, message in reader.iter_messages(topics=["/events"])]
    return summary, events


def check_log(path: Path, status: str, *error_parts: str) -> list[dict[str, Any]]:
    """The log is a finished MCAP file (summary, statistics, channels), its ``run_end``
    event has ``status``, and an error/warning event holds every part; returns the
    events."""
    summary, events = log_events(path)
    assert summary is not None and summary.statistics is not None
    topics = {channel.topic for channel in summary.channels.values()}
    assert {"/run/config", "/events", "/metrics"} <= topics, topics
    ends = [e for e in events if e["details"].get("kind") == "run_end"]
    assert len(ends) == 1 and ends[0]["details"]["status"] == status, ends
    if error_parts:
        problems = [e["message"] for e in events if e["level"] >= 3]
        assert any(all(p in m for p in error_parts) for m in problems), problems
    return events


# ------------------------------------------------------------------------- FMUs
_CRASHY = '''
    import math
    import os

    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
    from pythonfmu.enums import Fmi2Status


    class Crashy(Fmi2Slave):
        """x' = -x + u, y = sin 7t + 0.3 x, z = x cos 3t; from t >= fail_at, mode 1 raises,
        2 logs an error and returns False (discard: a refused step), 3 makes y NaN, 4 makes
        every output 1e200, 5 aborts the process (SIGABRT), 6 returns False without a word
        (PythonFMU then reports fmi2Terminated: the FMI 2 way to ask for the end)."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.x, self.y, self.z, self.u = 1.0, 0.0, 0.0, 0.0
            self.mode = 0
            self.fail_at = 0.5
            for name in ("x", "y", "z"):
                self.register_variable(Real(name, causality=Fmi2Causality.output))
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.tunable))
            self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

        def do_step(self, current_time, step_size):
            t = current_time + step_size
            failing = t >= self.fail_at - 1e-12
            if failing and self.mode == 1:
                raise RuntimeError(f"the model broke at t={t}")
            if failing and self.mode == 2:
                self.log(f"the step to t={t} is refused", status=Fmi2Status.error)
                return False
            if failing and self.mode == 6:
                return False
            if failing and self.mode == 5:
                os.abort()
            self.x += step_size * (-self.x + self.u)
            self.y = math.sin(7 * t) + 0.3 * self.x
            self.z = math.cos(3 * t) * self.x
            if failing and self.mode == 3:
                self.y = float("nan")
            if failing and self.mode == 4:
                self.x = self.y = self.z = 1e200
            return True
'''

#: 3 s training (300 steps), 1 s of MPC; a CRM with K = 4
CRASHY_SCENARIO = '''
name = "crashy"
step_size = 0.01

[[plants]]
name = "lag"
fmu = "Crashy.fmu"
parameters = { mode = 0, fail_at = 0.5 }

[[phases]]
name = "train"
duration = 3.0
excitation = { type = "schroeder", period = 0.5, n_harmonics = 8, amplitude = 2.0 }

[[phases]]
name = "control"
duration = 1.0
controller = "controller"

[model]
features = ["x", "y", "z"]
inputs = ["u"]
fit = ["train"]
n_clusters = 4
n_init = 2
k_selection = false

[controller]
period = 0.02
n_p = 5
target = { kind = "point", point = [0.5, 0.0, 0.0] }
'''


@pytest.fixture(scope="session")
def lorenz_fmu() -> Path:
    from crm_cosim.builtin import built_in_fmu

    return Path(built_in_fmu("lorenz", "2.0"))


@pytest.fixture(scope="session")
def bad_fmus(tmp_path_factory: pytest.TempPathFactory, lorenz_fmu: Path) -> dict[str, Path]:
    """Broken variants of the Lorenz FMU, by kind of damage."""
    folder = tmp_path_factory.mktemp("bad-fmus")
    with zipfile.ZipFile(lorenz_fmu) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}

    def variant(name: str, change: Any) -> Path:
        path = folder / name
        with zipfile.ZipFile(path, "w") as archive:
            for member, data in files.items():
                data = change(member, data)
                if data is not None:
                    archive.writestr(member, data)
        return path

    def xml(edit: Any) -> Any:
        return lambda member, data: edit(data) if member == "modelDescription.xml" else data

    (folder / "not_a_zip.fmu").write_text("this is not an FMU\n")
    with zipfile.ZipFile(folder / "zip_not_fmu.fmu", "w") as archive:
        archive.writestr("readme.txt", "a zip, but no modelDescription.xml")
    (folder / "extracted_without_xml").mkdir()
    return {
        "missing": folder / "missing.fmu",
        "not_a_zip": folder / "not_a_zip.fmu",
        "zip_not_fmu": folder / "zip_not_fmu.fmu",
        "folder_not_fmu": folder / "extracted_without_xml",
        "no_binary": variant("no_binary.fmu", lambda m, d: None if m.startswith("binaries/")
                             else d),
        "broken_xml": variant("broken_xml.fmu", xml(lambda d: d[: len(d) // 2])),
        "bad_version": variant("bad_version.fmu", xml(
            lambda d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="9.9"'))),
        "broken_binary": variant("broken_binary.fmu", lambda m, d: b"not a shared library"
                                 if m.endswith(".so") else d),
        "fixed_step": variant("fixed_step.fmu", xml(lambda d: d.replace(
            b'canHandleVariableCommunicationStepSize="true"',
            b'canHandleVariableCommunicationStepSize="false"').replace(
            b'stepSize="0.001"', b'stepSize="0.002"'))),
    }


@pytest.fixture(scope="session")
def crashy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with ``Crashy.fmu`` (pythonfmu, not written by the project) and
    ``crashy.toml`` using it by path."""
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("crashy")
    source = folder / "src" / "crashy.py"
    source.parent.mkdir()
    source.write_text(textwrap.dedent(_CRASHY))
    built = Path(FmuBuilder.build_FMU(source, dest=source.parent))
    shutil.move(built, folder / "Crashy.fmu")
    (folder / "crashy.toml").write_text(CRASHY_SCENARIO)
    return folder


@pytest.fixture(scope="session")
def lorenz_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The log of a completed short Lorenz run (several chunks)."""
    log = tmp_path_factory.mktemp("lorenz-log") / "short.mcap"
    result = cli("run", FIXED_POINT, "--output", log, "--quiet", *sets(*SHORT))
    assert result.returncode == 0, result.stderr
    return log
