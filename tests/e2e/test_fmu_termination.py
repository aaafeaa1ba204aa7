"""An FMU that asks to terminate ends ``run`` as completed (exit 0) at that time, with the
reason in the summary, on ``/events`` and in ``/metrics``, the later phases not run; the
replayed log says the same (issue 25)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.cosim.stair import build_stair_fmu
from tests.e2e.conftest import check_log, cli, no_traceback

_SCENARIO = '''
name = "stair"
step_size = 0.2

[[plants]]
name = "st"
fmu = "{fmu}"
kind = "{kind}"
isolation = "{isolation}"
parameters = {{ stop = 3.0 }}

[[phases]]
name = "a"
duration = 2.0

[[phases]]
name = "b"
duration = 4.0

[[phases]]
name = "c"
duration = 1.0
'''


@pytest.mark.parametrize(("version", "kind", "isolation"),
                         [("2.0", "cs", "none"), ("3.0", "me", "process")])
def test_a_terminating_fmu_completes_the_run(tmp_path: Path, version: str, kind: str,
                                             isolation: str) -> None:
    fmu = build_stair_fmu(tmp_path, version)
    scenario = tmp_path / "stair.toml"
    scenario.write_text(_SCENARIO.format(fmu=fmu.name, kind=kind, isolation=isolation))
    log = tmp_path / "stair.mcap"
    result = cli("run", scenario, "--output", log, cwd=tmp_path)
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    assert "scenario stair: completed, 3 s simulated" in result.stdout
    assert re.search(r"ended by +plant 'st' at t = 3 s: the FMU requested termination",
                     result.stdout)
    assert re.search(r"phases not run +c\n", result.stdout)
    events = check_log(log, "completed")
    kinds = {e["details"].get("kind"): e["message"] for e in events}
    assert kinds["plant_terminated"] == ("plant 'st' ended the run at t=3: the FMU "
                                         "requested termination")
    assert kinds["phase_not_run"].startswith("phase 'c' not run: ")
    with open(log, "rb") as stream:
        metrics = [json.loads(m.data) for _, _, m in
                   make_reader(stream).iter_messages(topics=["/metrics"])][-1]
    assert metrics["status"] == "completed"
    assert metrics["ended_by"] == {"plant": "st", "t": 3.0,
                                   "reason": "the FMU requested termination"}
    assert metrics["phases_not_run"] == ["c"]
    replayed = cli("replay", log, cwd=tmp_path)
    assert replayed.returncode == 0, replayed.stderr
    assert re.search(r"phases not run +c\n", replayed.stdout)
