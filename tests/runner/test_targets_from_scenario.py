"""Every target kind of a scenario's ``[controller]`` becomes the control issue's target,
bound to the fitted model (the short run's K = 6 model, rebuilt from its log)."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.control import targets
from crm_cosim.control.clusters import lobe_center
from crm_cosim.runner.build import build_controller
from crm_cosim.runner.replay import load_replay
from crm_cosim.scenario import load_scenario
from tests.runner.conftest import FIXED_POINT, SHORT, ShortRun


@pytest.fixture(scope="module")
def fitted(short_run: ShortRun):
    replay = load_replay(short_run.log)
    return replay.models["model"], replay.analysis["model"]


def controller_for(table: str, fitted) -> object:
    model, analysis = fitted
    scenario = load_scenario(FIXED_POINT, overrides=[*SHORT, f"controller.target={table}"],
                             check_fmus=False)
    mpc = build_controller("controller", scenario.controller, model, scenario.model, analysis)
    return mpc.target


def test_point_cluster_and_feature_goal_targets(fitted) -> None:
    model, _ = fitted
    point = controller_for("{kind = 'point', point = [1.0, 2.0, 3.0]}", fitted)
    assert isinstance(point.settings, targets.PointTarget)
    assert point.settings.hold == "admissible"  # the default: the nearest holdable state
    assert point.requested.tolist() == [1.0, 2.0, 3.0]
    assert point.point.tolist() == point.admissible.tolist() != [1.0, 2.0, 3.0]
    as_given = controller_for("{kind = 'point', point = [1.0, 2.0, 3.0], hold = 'requested'}",
                              fitted)
    assert as_given.point.tolist() == [1.0, 2.0, 3.0] and as_given.input_reference() is None
    cluster = controller_for("{kind = 'cluster', cluster = 4}", fitted)
    assert type(cluster.settings) is targets.ClusterTarget and cluster.cluster == 4
    assert cluster.requested.tolist() == model.centroids_[4].tolist()
    highest = controller_for("{kind = 'feature_goal', feature = 'z', goal = 'highest'}", fitted)
    assert highest.cluster == int(np.argmax(model.centroids_[:, 2]))
    lowest = controller_for("{kind = 'feature_goal', feature = 'x', goal = 'lowest'}", fitted)
    assert lowest.cluster == int(np.argmin(model.centroids_[:, 0]))


def test_lobe_hopping_and_flipper_targets(fitted) -> None:
    model, analysis = fitted
    clusters = targets.ClusterMap.from_model(model, analysis, ["x", "y", "z"])
    left = controller_for("{kind = 'lobe', lobe = 'left'}", fitted)
    assert isinstance(left.settings, targets.LobeTarget) and left.settings.lobe == "left"
    assert left.describe()["lobe"] == "left"
    right = controller_for("{kind = 'lobe', lobe = 'right'}", fitted)
    assert sorted(left.sequence + right.sequence) == list(range(6))  # two communities here
    x = model.centroids_[:, 0]  # left: the community with the lower mean x
    assert np.mean(x[left.sequence]) < np.mean(x[right.sequence])
    hopping = controller_for("{kind = 'hopping', clusters = [1, 3], cycle = false}", fitted)
    assert hopping.sequence == [1, 3] and not hopping.cycle
    between = controller_for("{kind = 'hopping', between = ['left', 'right']}", fitted)
    expected = [lobe_center(clusters, side, 0) for side in ("left", "right")]
    assert between.sequence == expected and expected[0] != expected[1]
    flipper = controller_for("{kind = 'flipper', flipper = 4, then = {kind = 'lobe', "
                             "lobe = 'right'}}", fitted)  # 2 s of data: no flipper found
    assert isinstance(flipper.settings, targets.FlipperTarget)
    assert (flipper.target_cluster, flipper.flipper_cluster) == (expected[1], 4)
    goal = controller_for("{kind = 'flipper', flipper = 4, then = {kind = 'feature_goal', "
                          "feature = 'z', goal = 'highest'}}", fitted)
    assert goal.target_cluster == int(np.argmax(model.centroids_[:, 2]))


def test_solver_options_reach_the_mpc_and_a_bad_one_names_the_controller(fitted) -> None:
    from crm_cosim.control.targets import TargetError
    from crm_cosim.errors import ControllerError

    model, analysis = fitted
    scenario = load_scenario(FIXED_POINT, overrides=[
        *SHORT, "controller.solver_options={convexify_strategy = 'regularize'}"],
        check_fmus=False)
    mpc = build_controller("controller", scenario.controller, model, scenario.model, analysis)
    assert mpc.mpc.settings is scenario.controller  # the table is the MPC's settings
    assert mpc.target.settings is scenario.controller.target
    assert mpc.mpc.settings.solver_options == {"convexify_strategy": "regularize"}
    bad = scenario.controller.model_copy(update={"solver_options": {"no_such_option": 1}})
    with pytest.raises(ControllerError, match="no_such_option") as info:
        build_controller("controller", bad, model, scenario.model, analysis)
    assert not isinstance(info.value, TargetError)
    missing = scenario.controller.model_copy(update={"target": load_scenario(
        FIXED_POINT, overrides=["controller.target={kind = 'cluster', cluster = 9}"],
        check_fmus=False).controller.target})
    with pytest.raises(TargetError, match="unknown target cluster 9"):
        build_controller("controller", missing, model, scenario.model, analysis)
