"""The MPC as a Controller: records, events, fallback during a run, horizons in the loop."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim import reference as ref
from crm_cosim.control.controller import MPCController
from crm_cosim.control.targets import ClusterTarget, HoppingTarget, PointTarget
from crm_cosim.cosim.protocols import Controller
from crm_cosim.errors import ControllerError

from .conftest import run_control
from .helpers import numpy_closed_loop


def test_is_a_controller(lorenz_model):
    controller = MPCController(lorenz_model, PointTarget(ref.FIXED_POINT))
    assert isinstance(controller, Controller)
    assert controller.period == 0.01
    assert controller.inputs == ("u",) and controller.outputs == ("x", "y", "z")


def test_checks_names_against_the_model(lorenz_model):
    with pytest.raises(ControllerError, match="2 outputs .* the model has 3 features"):
        MPCController(lorenz_model, PointTarget(ref.FIXED_POINT), outputs=("x", "y"))
    with pytest.raises(ControllerError, match="2 inputs .* the model has 1 inputs"):
        MPCController(lorenz_model, PointTarget(ref.FIXED_POINT), inputs=("u", "w"))
    with pytest.raises(ControllerError, match="ClusterTarget needs a cluster model"):
        MPCController(lorenz_model, ClusterTarget(3))


def test_unknown_target_cluster_is_a_clear_error(crm):
    with pytest.raises(ControllerError, match="unknown target cluster 12: the model has "
                                              "clusters 0..9"):
        MPCController(crm, ClusterTarget(12))


def test_control_horizon_holds_inputs_in_closed_loop(lorenz_model, test_end_state):
    controller = MPCController(lorenz_model, PointTarget(ref.FIXED_POINT), n_p=10, n_c=4)
    _, X, U, context = numpy_closed_loop(controller, test_end_state, 0.5)
    assert len(context.records) == 50
    for _, record in context.records:
        planned = np.array(record["planned"])[:, 0]
        np.testing.assert_array_equal(planned[3:], np.full(7, planned[3]))
        assert record["u"][0] == planned[0]
    # The applied input is piecewise constant over each 10 ms period.
    np.testing.assert_array_equal(U.reshape(50, 10), np.repeat(U[::10, None], 10, axis=1))


def test_records_are_published_per_sample(lorenz_model, test_end_state):
    controller = MPCController(lorenz_model, PointTarget(ref.FIXED_POINT))
    _, _, _, context = numpy_closed_loop(controller, test_end_state, 0.2)
    topics = {topic for topic, _ in context.records}
    assert topics == {"/mpc"}
    record = context.records[0][1]
    assert record["active"] and record["target"]["kind"] == "PointTarget"
    assert record["target"]["point"] == pytest.approx(list(ref.FIXED_POINT))
    assert np.array(record["predicted"]).shape == (11, 3)


def test_failing_solver_does_not_end_the_run(lorenz_fmu, fmu_experiment, lorenz_model):
    """Every second solve fails (forced): the run goes on, fallbacks are events."""
    controller = MPCController(lorenz_model, PointTarget(ref.FIXED_POINT))
    solver = controller.mpc._solver
    calls = {"n": 0}

    class Flaky:
        def __call__(self, **kwargs):
            calls["n"] += 1
            if calls["n"] % 2 == 0:
                raise RuntimeError("forced solver failure")
            return solver(**kwargs)

        def stats(self):
            return solver.stats()

    controller.mpc._solver = Flaky()
    run = run_control(lorenz_fmu, fmu_experiment, controller, duration=1.0)
    assert run.error is None
    t, X, U = run.arrays()
    assert t[-1] == pytest.approx(fmu_experiment.end_time + 1.0)
    warnings = [e for e in run.events if e.level == "warning"]
    assert len(warnings) == 50 == controller.fallbacks
    assert all(e.source == "controller" and e.details["fallback"] == "shifted_plan"
               for e in warnings)
    assert "forced solver failure" in warnings[0].message
    records = [r for _, _, r in run.records]
    assert sum(r["fallback"] is not None for r in records) == 50
    assert np.all(np.abs(U) <= 50.0)
    # Half the solves suffice to approach the fixed point.
    assert np.linalg.norm(X[-1] - ref.FIXED_POINT) < 2.0


def test_max_iter_zero_falls_back_every_sample(lorenz_model, test_end_state):
    controller = MPCController(lorenz_model, PointTarget(ref.FIXED_POINT),
                               solver_options={"max_iter": 0})  # the setting is >= 1
    _, _, U, context = numpy_closed_loop(controller, test_end_state, 0.1)
    assert [level for level, _, _ in context.events] == ["info"] * 2 + ["warning"] * 10
    # the first says how the MPC solves, the second the target's feasibility verdict
    assert context.events[0][1] == ("MPC on /mpc: single shooting, n_p=10, n_c=10, sqp, "
                                    "CasADi virtual machine")
    assert context.events[1][1].startswith("point target: nearest admissible steady state 0 "
                                           "away")
    assert context.events[1][2]["kind"] == "target_verdict"
    assert np.all(U == 0.0)  # previous input (zero at the start), never a crash


def test_hopping_switches_are_events(crm, crm_analysis, fmu_experiment, lorenz_fmu):
    tour = [7, 8, 9, 0]
    controller = MPCController(crm, HoppingTarget(tour, cycle=True), analysis=crm_analysis)
    run = run_control(lorenz_fmu, fmu_experiment, controller, duration=1.0)
    infos = [e for e in run.events if e.message.startswith("hopping target")]
    assert len(infos) >= 3
    assert all(e.details["target_cluster"] in tour for e in infos)
    targets = [r["target"]["cluster"] for _, _, r in run.records]
    assert len(set(targets)) >= 3


def test_controller_from_settings_and_scenario_tables(crm, crm_analysis):
    from crm_cosim.control import MPCSettings, make_target
    from crm_cosim.control.targets import TargetError

    settings = MPCSettings(n_p=8, n_c=4, R_u=1e-4)
    controller = MPCController(crm, make_target("lobe", lobe="right"), settings=settings,
                               analysis=crm_analysis)
    assert controller.mpc.settings is settings  # taken as it is, never rewritten
    assert controller.mpc.n_p == 8 and controller.mpc.n_c == 4
    assert len(controller.target.sequence) == 4
    point = MPCController(crm, make_target("point", point=[1.0, 2.0, 3.0], hold="requested"))
    assert point.target.reference().tolist() == [1.0, 2.0, 3.0]
    held = MPCController(crm, make_target("point", point=[1.0, 2.0, 3.0]))  # "admissible"
    assert held.target.requested.tolist() == [1.0, 2.0, 3.0]
    assert held.target.reference().tolist() == held.verdict.state.tolist()
    with pytest.raises(ControllerError, match="^ClusterMPC: horizon: unknown setting$"):
        MPCController(crm, PointTarget([0.0, 0.0, 0.0]), horizon=3)
    with pytest.raises(ControllerError, match="^ClusterMPC: n_p: Input should be greater than "
                                              "0 \\(got 0\\)$"):
        MPCController(crm, PointTarget([0.0, 0.0, 0.0]), settings=settings, n_p=0)
    with pytest.raises(TargetError, match="unknown target cluster 10"):
        MPCController(crm, make_target("cluster", cluster=10))
    changed = MPCController(crm, PointTarget([0.0, 0.0, 0.0]), settings=settings, n_p=12)
    assert (changed.mpc.n_p, changed.mpc.n_c, settings.n_p) == (12, 4, 8)


def test_non_finite_measurement_falls_back(crm):
    from .helpers import CollectingContext

    controller = MPCController(crm, PointTarget(ref.FIXED_POINT))
    context = CollectingContext()
    controller.start(0.0, context)
    u = controller(0.0, np.array([np.nan, 1.0, 2.0]))
    assert u.tolist() == [0.0]
    assert context.records[0][1]["status"] == "invalid_state"
    assert [level for level, _, _ in context.events] == ["info", "info", "warning"]


def test_inactive_and_active_records_have_the_same_keys(crm, crm_analysis):
    from crm_cosim.control.targets import FlipperTarget

    from .helpers import CollectingContext

    controller = MPCController(crm, FlipperTarget(ClusterTarget(3), crm_analysis.flippers[0]),
                               analysis=crm_analysis)
    target = controller.target
    context = CollectingContext()
    controller.start(0.0, context)
    flipper = crm.centroids_[target.flipper_cluster]
    elsewhere = crm.centroids_[target.target_cluster]
    assert controller(0.0, elsewhere).tolist() == [0.0]
    controller(0.01, flipper)
    inactive, active = context.records[0][1], context.records[1][1]
    assert not inactive["active"] and active["active"]
    assert set(inactive) == set(active)


def test_config_is_json_friendly(crm):
    import json

    controller = MPCController(crm, PointTarget(ref.FIXED_POINT), n_c=5)
    config = json.loads(json.dumps(controller.config()))
    assert config["mpc"]["n_c"] == 5 and config["mpc"]["n_reduced"] == 6
    assert config["mpc"]["n_state"] == 30 and config["model"] == "ClusterRegressionModel"
    assert config["target"]["kind"] == "PointTarget"


@pytest.mark.parametrize(("table", "expected_cluster"), [
    ({"kind": "point", "point": [-8.0, -8.0, 27.0]}, None),
    ({"kind": "cluster", "cluster": 4}, 4),
    ({"kind": "feature_goal", "feature": "z", "goal": "highest"}, "argmax_z"),
    ({"kind": "feature_goal", "feature": "x", "goal": "lowest"}, "argmin_x"),
    ({"kind": "hopping", "clusters": [7, 8, 9, 0], "cycle": True, "dwell_time": 0.05}, 7),
    ({"kind": "lobe", "lobe": "left"}, "tour"),
    ({"kind": "flipper", "then": {"kind": "cluster", "cluster": 2}}, 2),
])
def test_every_target_kind_runs_from_a_scenario_table(crm, crm_analysis, test_end_state,
                                                      table, expected_cluster):
    from crm_cosim.control import make_target

    from .helpers import numpy_closed_loop

    controller = MPCController(crm, make_target(**table), analysis=crm_analysis, n_p=10,
                               period=0.01)
    target = controller.target
    if expected_cluster == "argmax_z":
        assert target.cluster == int(np.argmax(crm.centroids_[:, 2]))
    elif expected_cluster == "argmin_x":
        assert target.cluster == int(np.argmin(crm.centroids_[:, 0]))
    elif expected_cluster == "tour":
        assert sorted(target.sequence) == [0, 7, 8, 9]
    elif expected_cluster is not None:
        assert getattr(target, "cluster", None) == expected_cluster or \
            getattr(target, "target_cluster", None) == expected_cluster
    _, _, U, context = numpy_closed_loop(controller, test_end_state, 0.3, t0=20.0)
    records = [r for topic, r in context.records if topic == "/mpc"]
    assert len(records) == 30 and controller.fallbacks == 0
    assert np.all(np.abs(U) <= 50.0)
    if table["kind"] == "flipper":
        assert not target.triggered and np.all(U == 0.0)  # no flipper in 0.3 s from here
    else:
        assert np.any(U != 0.0)
    if table["kind"] == "hopping":
        assert any("hopping target" in message for _, message, _ in context.events)
