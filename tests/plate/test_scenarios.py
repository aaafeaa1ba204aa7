"""The plate scenarios: they validate, run end to end (shortened), and compare to baseline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crm_cosim.errors import LogError
from crm_cosim.plate.compare import format_comparison, plate_comparison, residence

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SHORT = ["phases[0].duration=12.0", "phases[1].duration=2.0", "phases[2].duration=4.0",
         "phases[3].duration=4.0"]


def window_by_hand(log, phase: str) -> dict[str, np.ndarray]:
    """A phase's steps from the log's arrays, t in (start, end]: the outputs at the end of
    each step and the jet applied over it."""
    plant = log.plants["plate"]
    (start, end), = [(p.start, p.end) for p in log.phases if p.name == phase]
    index = np.flatnonzero((plant.t > start + 1e-9) & (plant.t <= end + 1e-9))
    columns = {n: plant.outputs[index, j] for j, n in enumerate(plant.output_names)}
    columns["u_jet"] = plant.inputs[index, plant.input_names.index("u_jet")]
    return columns


@pytest.mark.parametrize("name", ["plate_high_lift", "plate_low_drag", "plate_hopping"])
def test_plate_scenarios_validate(name):
    from crm_cosim.scenario import load_scenario

    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    assert scenario.model.features == ["C_L", "C_L_dot", "C_D"]
    assert scenario.model.n_clusters == 10 and scenario.model.poly_order == 1
    assert [p.name for p in scenario.phases] == ["train", "test", "baseline", "control"]
    control = scenario.phases[-1].duration
    assert control >= 3 / 0.245  # at least three shedding cycles


def test_shortened_high_lift_run_and_comparison(tmp_path, monkeypatch):
    import tempfile

    from mcap.reader import make_reader

    from crm_cosim.cli import main
    from crm_cosim.runner.replay import load_replay
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.runner.summary import format_summary
    from crm_cosim.scenario import load_scenario
    from tests.runner.logcheck import check_log

    folders = []
    mkdtemp = tempfile.mkdtemp

    def recording_mkdtemp(*args, **kwargs):
        folder = mkdtemp(*args, **kwargs)
        if str(kwargs.get("prefix", "")).startswith("crm-cosim-plate-images"):
            folders.append(folder)
        return folder

    monkeypatch.setattr(tempfile, "mkdtemp", recording_mkdtemp)
    scenario = load_scenario(SCENARIOS / "plate_high_lift.toml", overrides=SHORT)
    result = run_scenario(scenario, tmp_path / "run.mcap", quiet=True)
    assert result.summary.status == "completed"
    text = format_summary(result.summary)
    assert text.startswith("scenario plate_high_lift: completed, 22 c/U simulated")
    assert "valid prediction time" in text and " s\n" not in text.split("wall time")[0]
    assert "test: NRMSE 1 c/U ahead (controller horizon)  C_L " in text  # n_p x period
    assert "time to stay within 0.05 " in text  # the scenario's reach_radius
    # vorticity images every 0.5 c/U, as foxglove.CompressedImage, read by mcap's own reader
    assert len(folders) == 1 and not Path(folders[0]).exists()  # the image folder is gone
    with open(tmp_path / "run.mcap", "rb") as stream:
        reader = make_reader(stream)
        images = list(reader.iter_messages(topics=["/plate/vorticity"]))
    assert images and all(s.name == "foxglove.CompressedImage" for s, _, _ in images)
    assert check_log(tmp_path / "run.mcap")["/plate/vorticity"] == 45
    assert [m.log_time for _, _, m in images] == [int(k * 0.5e9) for k in range(45)]
    assert all(b'"format":"png"' in m.data.replace(b" ", b"") for _, _, m in images)
    replay = load_replay(tmp_path / "run.mcap")
    logged = replay.log.images["/plate/vorticity"]
    assert len(logged) == 45 and all(d[:8] == b"\x89PNG\r\n\x1a\n" for _, d, _ in logged)
    assert "/plate/vorticity" not in replay.log.records
    assert main(["replay", str(tmp_path / "run.mcap"), "--plots", str(tmp_path / "figs"),
                 "--export-images", str(tmp_path / "img")]) == 0
    assert (tmp_path / "figs" / "model_cluster_images.png").stat().st_size > 10_000
    exported = sorted((tmp_path / "img" / "plate" / "vorticity").iterdir())
    assert len(exported) == 45 and exported[1].name == "000000.500000.png"
    assert exported[1].read_bytes() == logged[1][1]
    comparison = plate_comparison(replay)
    base, ctrl = comparison["baseline"], comparison["control"]
    assert base["c_mu_mean"] == 0.0 and ctrl["c_mu_mean"] > 0.0
    assert base["duration"] == pytest.approx(4.0)
    assert sum(ctrl["residence"]["fraction"]) == pytest.approx(1.0)
    # the comparison's numbers, recomputed here from the log's arrays
    by_hand = {phase: window_by_hand(replay.log, phase) for phase in ("baseline", "control")}
    for phase, figures in by_hand.items():
        stats = comparison[phase]
        assert stats["cl_mean"] == pytest.approx(figures["C_L"].mean(), rel=1e-12)
        assert stats["cl_var"] == pytest.approx(figures["C_L"].var(), rel=1e-9)
        assert stats["cd_mean"] == pytest.approx(figures["C_D"].mean(), rel=1e-12)
        assert stats["cd_var"] == pytest.approx(figures["C_D"].var(), rel=1e-9)
        assert stats["c_mu_mean"] == pytest.approx(figures["C_mu"].mean(), rel=1e-12, abs=0)
        assert stats["u_rms"] == pytest.approx(np.sqrt(np.mean(figures["u_jet"] ** 2)),
                                               rel=1e-9, abs=1e-15)
    cl_change = 100 * (by_hand["control"]["C_L"].mean() / by_hand["baseline"]["C_L"].mean() - 1)
    cd_change = 100 * (by_hand["control"]["C_D"].mean() / by_hand["baseline"]["C_D"].mean() - 1)
    assert comparison["change"]["cl_mean_percent"] == pytest.approx(cl_change, rel=1e-9)
    assert comparison["change"]["cd_mean_percent"] == pytest.approx(cd_change, rel=1e-9)
    # The paper's actuator (|u_jet| <= U, C_mu <= 0.0154) cannot move the mean lift by more
    # than a few per cent: open loop it moves it by 0.4-0.5 % per C_mu = 0.0057 at 16-64
    # cells per chord, and the full closed-loop run gains +0.24 % (docs/manual/plate.md).
    # While the jet's own push was booked as lift, this shortened run "gained" +30 %.
    assert abs(cl_change) < 3.0
    assert ctrl["c_mu_mean"] > 0.003  # the controller does use the jet, at the paper's order
    # the momentum source injects exactly its nominal coefficient, reported side by side
    assert ctrl["c_mu_injected_mean"] == pytest.approx(ctrl["c_mu_mean"], rel=1e-9)
    assert "mean C_mu (injected)" in format_comparison(comparison)
    jet = by_hand["control"]["C_jet"]  # the jet's own force: logged apart, not in C_L
    assert np.all(by_hand["baseline"]["C_jet"] == 0.0) and np.abs(jet).max() > 0.01
    text = format_comparison(comparison)
    row = next(line for line in text.splitlines() if line.strip().startswith("mean C_L"))
    assert row.split() == ["mean", "C_L", f"{by_hand['baseline']['C_L'].mean():.4f}",
                           f"{by_hand['control']['C_L'].mean():.4f}", f"{cl_change:+.2f}", "%"]
    # the controller steered to the cluster whose centroid has the highest C_L
    centroids = np.asarray(replay.log.models["model"]["centroids"])
    targets = {record["cluster"] for record in replay.data.mpc["controller"]["target"]}
    assert targets == {int(np.argmax(centroids[:, 0]))}
    assert comparison["clusters"]["highest_lift"] == int(np.argmax(centroids[:, 0]))
    # the replayed log rebuilds the same controller: minmax over the training data's ranges
    from crm_cosim.runner.build import build_controller

    rebuilt = build_controller("controller", replay.scenario.controller, replay.models["model"],
                               replay.scenario.model, replay.analysis.get("model")).mpc
    train = window_by_hand(replay.log, "train")
    span = np.array([np.ptp(train[n]) for n in ("C_L", "C_L_dot", "C_D")])
    assert rebuilt.settings.feature_scaling == "minmax"
    np.testing.assert_allclose(rebuilt.feature_range, span, rtol=1e-12)
    with pytest.raises(LogError, match="no phase 'nope'"):
        plate_comparison(replay, control="nope")


@pytest.mark.parametrize("name, target", [("plate_low_drag", "lowest_drag"),
                                          ("plate_hopping", None)])
def test_shortened_low_drag_and_hopping_runs(tmp_path, name, target):
    from crm_cosim.runner.replay import load_replay
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.scenario import load_scenario

    scenario = load_scenario(SCENARIOS / f"{name}.toml", overrides=SHORT)
    result = run_scenario(scenario, tmp_path / "run.mcap", quiet=True)
    assert result.summary.status == "completed"
    control = result.summary.controllers["controller"]
    # An SQP solve that stops at "Search_Direction_Becomes_Too_Small" from a warm start
    # that was already optimal (the jet held at its bound) passes the MPC's first-order
    # check and counts as solved; before that check 1 (low drag) and 2-4 (hopping) of
    # these 40 were failures whose fallback applied the same input.
    solver = control["solver"]
    assert solver["solves"] == 40 and solver["failures"] == 0
    assert solver["fallbacks"] == solver["failures"]
    replay = load_replay(tmp_path / "run.mcap")
    comparison = plate_comparison(replay)
    assert comparison["control"]["c_mu_mean"] > 0.0
    centroids = np.asarray(replay.log.models["model"]["centroids"])
    targets = replay.data.mpc["controller"]["target"]
    if target is not None:  # the cluster whose centroid has the lowest C_D
        assert {record["cluster"] for record in targets} == {int(np.argmin(centroids[:, 2]))}
        assert comparison["clusters"][target] == int(np.argmin(centroids[:, 2]))
        # the paper's actuator moves the mean drag by 0.1 % per C_mu = 0.0057 open loop;
        # closed loop it cannot reach the paper's -5 % (docs/manual/plate.md)
        assert abs(comparison["change"]["cd_mean_percent"]) < 2.0
    else:  # hopping between the low- and high-lift communities
        assert control["target"].startswith("hopping")
        analysis = replay.log.models["model"]["analysis"]
        flippers = set(analysis["flippers"] or ())
        communities = [c for c in analysis["communities"] if not set(c) <= flippers]
        lift = [np.mean(centroids[c, 0]) for c in communities]
        low, high = communities[int(np.argmin(lift))], communities[int(np.argmax(lift))]
        sequence = targets[0]["sequence"]
        in_low, in_high = [c for c in sequence if c in low], [c for c in sequence if c in high]
        assert len(sequence) == 2 and len(in_low) == len(in_high) == 1 and in_low != in_high
        assert {record["cluster"] for record in targets} <= set(sequence)


@pytest.mark.parametrize("change, key, message", [
    ('parameter = "snapshot_dir"', 'parameter = "domain_height"',
     "'domain_height' is a Real variable of plate"),
    ('parameter = "snapshot_dir"', 'parameter = "nope"', "'nope' is not a settable variable"),
    ('topic = "/plate/vorticity"', 'topic = "/mpc"', "one of the log's own channels"),
    ("snapshot_interval = 0.5", 'snapshot_interval = 0.5\nsnapshot_dir = "x"',
     "'snapshot_dir' is set by 'images'"),
])
def test_bad_images_settings_are_one_line_scenario_errors(tmp_path, change, key, message):
    from crm_cosim.errors import ScenarioError
    from crm_cosim.scenario import check_plant_variables, load_scenario

    text = (SCENARIOS / "plate_high_lift.toml").read_text()
    assert change in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(change, key))
    with pytest.raises(ScenarioError, match=message) as caught:
        check_plant_variables(load_scenario(bad))
    assert "\n" not in caught.value.one_line() and "bad.toml" in caught.value.one_line()


def test_two_plants_cannot_share_an_image_topic(tmp_path):
    from crm_cosim.errors import ScenarioError
    from crm_cosim.scenario import check_plant_variables, load_scenario

    text = (SCENARIOS / "plate_high_lift.toml").read_text()
    start, end = text.index("[[plants]]"), text.index("[[phases]]")
    second = text[start:end].replace('name = "plate"', 'name = "plate2"')
    bad = tmp_path / "two.toml"
    bad.write_text(text[:end] + second + text[end:])
    with pytest.raises(ScenarioError, match="'/plate/vorticity' is already the image topic "
                       "of plant 'plate'"):
        check_plant_variables(load_scenario(bad))


def test_residence_fractions_and_stays():
    labels = np.array([0, 0, 1, 1, 1, 0, 2, 2])
    res = residence(labels, 0.5, 4)
    assert res["fraction"] == [3 / 8, 3 / 8, 2 / 8, 0.0]
    assert res["mean_stay"] == [0.75, 1.5, 1.0, 0.0]


def test_replayed_csv_plant_rejects_parameters(tmp_path):
    from crm_cosim.errors import ScenarioError
    from crm_cosim.scenario import load_scenario

    text = (SCENARIOS / "plate_replay_fit.toml").read_text()
    log = (SCENARIOS.parent / "crm_cosim" / "plate" / "data" / "plate_force_log.csv").as_posix()
    text = text.replace('replay = "plate_force_log"',
                        f'replay = "{log}"\nparameters = {{ Re = 100.0 }}')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ScenarioError, match="parameters only apply to an FMU plant"):
        load_scenario(bad)
    as_fmu = tmp_path / "as_fmu.toml"
    as_fmu.write_text(text.replace(f'replay = "{log}"\nparameters = {{ Re = 100.0 }}',
                                   f'fmu = "{log}"'))
    with pytest.raises(ScenarioError, match="is a recorded log, not an FMU: replay it"):
        load_scenario(as_fmu)


def test_the_open_loop_study_is_a_sweep_of_a_scenario_with_per_phase_means(tmp_path):
    """scenarios/sweeps/plate_actuator.toml: 11 forcings of the paper's actuator at 16, 32
    and 64 cells per chord, each run validated; one shortened run of its base scenario
    summarises each phase's signals as the log's own arrays give them."""
    from crm_cosim.runner.replay import load_replay
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.runner.summary import format_summary
    from crm_cosim.scenario import load_scenario
    from crm_cosim.sweep.engine import plan_runs
    from crm_cosim.sweep.spec import load_sweep

    runs = plan_runs(load_sweep(SCENARIOS / "sweeps" / "plate_actuator.toml"))
    assert len(runs) == 33
    amplitudes = {r.scenario.phases[1].excitation.value for r in runs
                  if r.scenario.phases[1].excitation.type == "constant"}
    # steady C_mu = (2 sigma/c) u^2 at the paper's 0.0019 and 0.0057, both signs, and zero
    assert sorted(round(2 * 0.0077 * a * a, 6) for a in amplitudes) == \
        [0.0, 0.0019, 0.0019, 0.0057, 0.0057]
    scenario = load_scenario(SCENARIOS / "plate_open_loop.toml", overrides=[
        "phases.adapt.duration=0.5", "phases.record.duration=1.0",
        "phases.record.excitation={type = 'constant', value = 0.6}"])
    result = run_scenario(scenario, tmp_path / "run.mcap", quiet=True)
    assert result.summary.status == "completed"
    record = result.summary.phases["record"]["plate"]
    by_hand = window_by_hand(load_replay(tmp_path / "run.mcap").log, "record")
    assert len(by_hand["C_L"]) == 20
    for name in ("C_L", "C_D", "C_mu"):
        assert record["outputs"][name]["mean"] == pytest.approx(by_hand[name].mean(), rel=1e-12)
    assert record["outputs"]["C_mu"]["mean"] == pytest.approx(2 * 0.0077 * 0.36, rel=1e-12)
    assert record["inputs"]["u_jet"]["mean"] == pytest.approx(0.6, rel=1e-12)
    assert result.summary.phases["adapt"]["plate"]["outputs"]["C_mu"]["mean"] == 0.0
    text = format_summary(result.summary)
    assert "phase record (plate)" in text and "C_L: mean ± std" in text
