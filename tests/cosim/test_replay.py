"""The replay plant: a recorded CSV log as an open-loop plant."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.control.excitation import Constant, SignalController
from crm_cosim.cosim.orchestrator import Orchestrator
from crm_cosim.cosim.replay_plant import ReplayPlant
from crm_cosim.errors import PlantError


@pytest.fixture
def force_log(tmp_path):
    path = tmp_path / "forces.csv"
    t = np.arange(0.0, 1.0001, 0.1)
    rows = "\n".join(f"{ti:.1f},{np.sin(ti):.12f},{2 * ti:.12f}" for ti in t)
    path.write_text("time,CL,CD\n" + rows + "\n")
    return path


def test_replay_interpolates_linearly_and_ignores_inputs(force_log, recorder):
    plant = ReplayPlant(force_log, "dns", inputs=("jet",))
    assert plant.output_names == ("CL", "CD") and plant.input_names == ("jet",)
    assert "open-loop" in plant.description and "do not respond to inputs" in plant.description
    with Orchestrator([plant], 0.05, observers=[recorder]) as orchestrator:
        orchestrator.run_phase("replay", 1.0, SignalController("dns.jet", Constant(5.0)))
    rows = recorder.array("dns")  # t, jet, CL, CD
    t = rows[:, 0]
    sample_t = np.arange(0.0, 1.0001, 0.1)
    np.testing.assert_allclose(rows[:, 2], np.interp(t, sample_t, np.sin(sample_t)), atol=1e-12)
    np.testing.assert_allclose(rows[:, 3], 2 * t, atol=1e-12)
    assert np.all(rows[:, 1] == 5.0)
    assert recorder.info.plants[0].description == plant.description


def test_replay_outside_the_recording_is_an_error(force_log, recorder):
    plant = ReplayPlant(force_log, "dns", outputs=["CD"])
    with pytest.raises(PlantError, match=r"plant 'dns': t=1\.1 is outside the recording "
                                         r"forces\.csv \(t in \[0, 1\]\)"):
        with Orchestrator([plant], 0.1, observers=[recorder]) as orchestrator:
            orchestrator.run_phase("replay", 2.0)
    assert recorder.errors()[0].source == "dns" and recorder.calls[-1] == "end"


def test_replay_file_errors(tmp_path, force_log):
    with pytest.raises(PlantError, match=r"no column named 'CM'; columns: CL, CD"):
        ReplayPlant(force_log, outputs=["CM"])
    with pytest.raises(PlantError, match=r"replay log not found: .*nope\.csv"):
        ReplayPlant(tmp_path / "nope.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("time,CL\n0,1\n0.1,abc\n")
    with pytest.raises(PlantError, match=r"bad\.csv: line 3: not a number"):
        ReplayPlant(bad)
    backwards = tmp_path / "backwards.csv"
    backwards.write_text("time,CL\n0,1\n0.2,1\n0.1,1\n")
    with pytest.raises(PlantError, match=r"backwards\.csv: line 4: time must increase"):
        ReplayPlant(backwards)
    with pytest.raises(PlantError, match=r"no time column named 't'; columns: time, CL, CD"):
        ReplayPlant(force_log, time_column="t")
