"""Targets: construction from primitives, binding to clusters, hopping, flipper trigger."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.control.targets import (
    ClusterMap,
    ClusterTarget,
    FeatureGoalTarget,
    FlipperTarget,
    HoppingTarget,
    LobeTarget,
    PointTarget,
    make_target,
)
from crm_cosim.errors import ControllerError

# Six clusters on two "lobes" (x < 0: 0, 1, 2; x > 0: 3, 4, 5) plus transitions
# 0→1→2→0 and 3→4→5→3, with 2 and 5 also flipping to the other lobe.
CENTROIDS = np.array([[-8.0, 0.0, 20.0], [-10.0, 3.0, 30.0], [-6.0, -3.0, 35.0],
                      [8.0, 0.0, 20.0], [10.0, 3.0, 30.0], [6.0, -3.0, 35.0]])


def clusters() -> ClusterMap:
    P = np.zeros((6, 6))
    P[1, 0] = P[2, 1] = P[4, 3] = P[5, 4] = 1.0
    P[0, 2], P[3, 2] = 0.5, 0.5
    P[3, 5], P[0, 5] = 0.5, 0.5
    return ClusterMap(CENTROIDS, transitions=P, communities=[[0, 1, 2], [3, 4, 5]],
                      flippers=[2], feature_names=("x", "y", "z"))


def test_point_target():
    target = PointTarget([1.0, 2.0, 3.0])
    target.bind(None)
    np.testing.assert_array_equal(target.reference(), [1.0, 2.0, 3.0])
    with pytest.raises(ControllerError, match="point has 2 entries, the model has 3"):
        PointTarget([1.0, 2.0]).bind(clusters())
    with pytest.raises(ControllerError, match="finite numbers"):
        PointTarget([np.nan, 0.0, 0.0])


def test_cluster_target_and_unknown_cluster():
    target = ClusterTarget(4)
    target.bind(clusters())
    np.testing.assert_array_equal(target.reference(), CENTROIDS[4])
    assert target.describe()["cluster"] == 4
    with pytest.raises(ControllerError, match="unknown target cluster 6: the model has "
                                              "clusters 0..5"):
        ClusterTarget(6).bind(clusters())
    with pytest.raises(ControllerError, match="needs a cluster model"):
        ClusterTarget(1).bind(None)
    with pytest.raises(ControllerError, match="integer cluster index"):
        ClusterTarget("one").bind(clusters())


def test_feature_goal_resolves_to_a_cluster():
    high = FeatureGoalTarget("z", "highest")
    high.bind(clusters())
    assert high.cluster in (2, 5)  # z = 35 (first of the maxima)
    low = FeatureGoalTarget(0, "lowest")
    low.bind(clusters())
    assert low.cluster == 1
    with pytest.raises(ControllerError, match="unknown feature 'lift'"):
        FeatureGoalTarget("lift").bind(clusters())
    with pytest.raises(ControllerError, match="goal must be 'highest' or 'lowest'"):
        FeatureGoalTarget("x", "max")


def test_hopping_switches_when_reached_and_cycles():
    target = HoppingTarget([3, 4, 5], cycle=True)
    target.bind(clusters())
    target.reset(0.0)
    assert target.update(0.0, CENTROIDS[0], 0) == []
    assert target.cluster == 3
    events = target.update(0.01, CENTROIDS[3], 3)
    assert target.cluster == 4 and events[0].details["reason"] == "reached"
    target.update(0.02, CENTROIDS[4], 4)
    target.update(0.03, CENTROIDS[5], 5)
    assert target.cluster == 3  # cycled


def test_hopping_without_cycle_stays_at_the_last_cluster():
    target = HoppingTarget([3, 4])
    target.bind(clusters())
    target.reset(0.0)
    target.update(0.0, CENTROIDS[3], 3)
    assert target.update(0.01, CENTROIDS[4], 4) == []
    assert target.cluster == 4


def test_hopping_by_distance_and_dwell_time():
    target = HoppingTarget([3, 4], reach_distance=1.0, dwell_time=0.5, cycle=True)
    target.bind(clusters())
    target.reset(10.0)
    target.update(10.0, CENTROIDS[0], 0)
    target.update(10.1, CENTROIDS[3] + 0.5, 0)  # within 1.0 though assigned elsewhere
    assert target.cluster == 4
    assert target.update(10.3, CENTROIDS[0], 0) == []
    events = target.update(10.6, CENTROIDS[0], 0)  # 0.5 s without reaching 4
    assert target.cluster == 3 and events[0].details["reason"] == "dwell_time"


def test_hopping_rejects_unknown_clusters_and_bad_options():
    with pytest.raises(ControllerError, match="unknown hopping cluster 9"):
        HoppingTarget([1, 9]).bind(clusters())
    with pytest.raises(ControllerError, match="sequence is empty"):
        HoppingTarget([])
    with pytest.raises(ControllerError, match="dwell_time must be > 0"):
        HoppingTarget([1], dwell_time=0.0)


def test_lobe_target_tours_one_community_without_flippers():
    left = LobeTarget("left")
    left.bind(clusters())
    assert sorted(left.sequence) == [0, 1]  # flipper 2 left out
    right = LobeTarget("right", include_flippers=True)
    right.bind(clusters())
    assert sorted(right.sequence) == [3, 4, 5]
    seq = right.sequence
    start = seq.index(3)
    assert [seq[(start + i) % 3] for i in range(3)] == [3, 4, 5]  # the flow's direction
    right.reset(0.0)
    right.update(0.0, CENTROIDS[4] + 0.1, 4)  # starts after the nearest cluster
    assert right.cluster == 5
    with pytest.raises(ControllerError, match="unknown community 5"):
        LobeTarget(5).bind(clusters())
    with pytest.raises(ControllerError, match="needs the model's cluster communities"):
        LobeTarget("left").bind(ClusterMap(CENTROIDS))
    with pytest.raises(ControllerError, match="lobe must be 'left', 'right'"):
        LobeTarget("up")


def test_flipper_target_waits_for_the_flipper():
    target = FlipperTarget(4)
    target.bind(clusters())
    assert target.flipper_cluster == 2
    target.reset(0.0)
    for k, cluster in enumerate([0, 1, 0, 1]):
        target.update(0.01 * k, CENTROIDS[cluster], cluster)
        assert target.reference() is None
    events = target.update(0.05, CENTROIDS[2], 2)
    assert len(events) == 1 and target.trigger_time == 0.05
    np.testing.assert_array_equal(target.reference(), CENTROIDS[4])
    target.update(0.06, CENTROIDS[0], 0)  # stays active
    assert target.reference() is not None
    with pytest.raises(ControllerError, match="unknown flipper cluster 8"):
        FlipperTarget(4, 8).bind(clusters())
    with pytest.raises(ControllerError, match="unknown target cluster 11"):
        FlipperTarget(11).bind(clusters())
    with pytest.raises(ControllerError, match="names none"):
        FlipperTarget(4).bind(ClusterMap(CENTROIDS))


def test_make_target_from_scenario_primitives():
    assert isinstance(make_target("point", point=[0, 0, 0]), PointTarget)
    hop = make_target("hopping", clusters=[1, 2], cycle=True, dwell_time=0.2)
    assert isinstance(hop, HoppingTarget) and hop.cycle
    with pytest.raises(ControllerError, match="unknown target kind 'orbit'"):
        make_target("orbit")
    with pytest.raises(ControllerError, match="target 'cluster'"):
        make_target("cluster", clusters=3)


def test_cluster_map_from_a_model_without_clusters():
    with pytest.raises(ControllerError, match="has no clusters"):
        ClusterMap.from_model(object())


def test_lobe_centre_is_the_lobe_cluster_nearest_to_its_mean():
    from crm_cosim.control.targets import lobe_center, lobe_members

    assert lobe_members(clusters(), "right") == [3, 4, 5]
    members = lobe_members(clusters(), "right")
    points = CENTROIDS[members]
    expected = members[int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    assert lobe_center(clusters(), "right") == expected
    assert lobe_center(clusters(), "left") in (0, 1)
