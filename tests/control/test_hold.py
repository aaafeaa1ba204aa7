"""Holding targets (issue 26): the MPC's input reference, the controller's feasibility
verdict before control, the target modes ``hold = "requested" | "admissible"`` and the
summary's distances to the requested and to the admissible target."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from crm_cosim import reference as ref
from crm_cosim.control.controller import MPCController
from crm_cosim.control.mpc import FORMULATIONS, ClusterMPC
from crm_cosim.control.targets import ClusterTarget, PointTarget, make_target
from crm_cosim.errors import ControllerError
from crm_cosim.model.crm import ClusterRegressionModel
from crm_cosim.runner.records import RunSummary
from crm_cosim.runner.summary import control_summary, format_summary

from .helpers import CollectingContext, IdentityModel, lorenz_dynamics, numpy_closed_loop


def on_curve(x: float) -> tuple[np.ndarray, np.ndarray]:
    """A steady state of the true Lorenz system and its input."""
    z = ref.RHO * x * x / (ref.BETA + x * x)
    y = x * (ref.RHO - z)
    return np.array([x, y, z]), np.array([-ref.SIGMA * (y - x)])


@pytest.fixture(scope="module")
def lorenz() -> IdentityModel:
    return IdentityModel(lorenz_dynamics())


@pytest.fixture(scope="module")
def reference_crm() -> ClusterRegressionModel:
    data = ref.lorenz_reference_data()
    return ClusterRegressionModel(n_clusters=10, poly_order=2, random_state=0).fit(
        data.X_train, data.U_train, data.t_train)


# ------------------------------------------------------------ the MPC's input reference
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_input_reference_makes_a_steady_state_free_to_hold(formulation):
    state, u_s = on_curve(-8.0)  # u_s = 9.6, inside the bounds
    mpc = ClusterMPC(lorenz_dynamics(), n_p=10, R_u=1.0, R_du=1e-3, formulation=formulation)
    held = mpc.solve(state, state, u_prev=u_s, u_ref=u_s)
    assert held.success
    np.testing.assert_allclose(held.planned[:, 0], u_s[0], atol=1e-5)
    assert held.cost == pytest.approx(0.0, abs=1e-8)
    # without it R_u pulls the input towards zero: the plant is not held there
    mpc.reset()
    pulled = mpc.solve(state, state, u_prev=u_s)
    assert abs(pulled.u[0]) < abs(u_s[0]) - 0.1
    assert pulled.cost > 1.0


def test_input_reference_is_checked():
    mpc = ClusterMPC(lorenz_dynamics())
    with pytest.raises(ControllerError, match="u_ref must be 1 finite number"):
        mpc.solve(ref.FIXED_POINT, ref.FIXED_POINT, u_ref=[1.0, 2.0])
    with pytest.raises(ControllerError, match="u_ref must be 1 finite number"):
        mpc.solve(ref.FIXED_POINT, ref.FIXED_POINT, u_ref=[np.nan])


# ------------------------------------------------------------ the controller's verdict
def test_hold_is_a_target_key_with_two_values():
    assert PointTarget([1.0, 2.0, 3.0]).hold == "admissible"  # the default
    assert ClusterTarget(3).hold == "admissible"
    assert PointTarget([1.0, 2.0, 3.0], hold="requested").hold == "requested"
    assert ClusterTarget(3, hold="admissible").hold == "admissible"
    assert make_target("cluster", cluster=3, hold="admissible").hold == "admissible"
    with pytest.raises(ValidationError):
        PointTarget([1.0, 2.0, 3.0], hold="cell")  # not built yet


def test_requested_point_gets_its_verdict_and_is_tracked_as_given(lorenz):
    controller = MPCController(lorenz, PointTarget(ref.OFF_ATTRACTOR_POINT, hold="requested"))
    verdict = controller.verdict
    assert verdict is not None and verdict.feasible
    assert verdict.distance == pytest.approx(5.045, abs=1e-3)
    np.testing.assert_array_equal(controller.target.reference(), ref.OFF_ATTRACTOR_POINT)
    assert controller.target.input_reference() is None
    assert controller.verdict_line == (
        "point target: nearest admissible steady state 5.05 away at (-11.4, -6.41, 27.4), "
        'u = (-50); the controller tracks the point as requested (hold = "requested")')
    described = controller.target.describe()
    assert described["requested"] == pytest.approx(list(ref.OFF_ATTRACTOR_POINT))
    assert described["admissible"] == pytest.approx(list(verdict.state))
    context = CollectingContext()
    controller.start(0.0, context)
    level, message, details = context.events[-1]
    assert (level, message) == ("info", controller.verdict_line)
    assert details["kind"] == "target_verdict"
    assert details["verdict"]["hold"] == "requested"
    json.dumps(details["verdict"])


def test_admissible_point_is_held_in_closed_loop(lorenz):
    controller = MPCController(lorenz, PointTarget(ref.OFF_ATTRACTOR_POINT),  # the default
                               n_p=10, period=0.01, R_u=1e-4, R_du=1e-4)
    x_s, u_s = controller.verdict.state, controller.verdict.input
    np.testing.assert_array_equal(controller.target.reference(), x_s)
    np.testing.assert_array_equal(controller.target.input_reference(), u_s)
    assert controller.verdict_line.endswith('the controller holds it (hold = "admissible")')
    t, X, U, context = numpy_closed_loop(controller, ref.X0, 4.0)
    final = np.linalg.norm(X[-1] - x_s)
    assert final < 0.1  # the goal for the off-attractor scenario
    assert np.linalg.norm(X[-1] - ref.OFF_ATTRACTOR_POINT) == pytest.approx(5.045, abs=0.1)
    assert U[-1] == pytest.approx(u_s[0], abs=1.0)


def test_cluster_verdicts_of_the_crm(reference_crm):
    holdable = MPCController(reference_crm, ClusterTarget(3, hold="admissible"),
                             outputs=("x", "y", "z"))
    assert holdable.verdict.feasible
    assert reference_crm.assign(holdable.target.reference()) == 3
    assert holdable.verdict_line.startswith(
        "cluster 3: nearest admissible steady state inside its cell")
    out_of_reach = MPCController(reference_crm, ClusterTarget(1, hold="admissible"),
                                 u_min=-5.0, u_max=5.0)
    assert not out_of_reach.verdict.feasible
    np.testing.assert_array_equal(out_of_reach.target.reference(),
                                  reference_crm.centroids_[1])
    assert out_of_reach.target.input_reference() is None
    assert out_of_reach.verdict_line == (
        "cluster 1: no steady state of the model inside its cell within |u| ≤ 5; the "
        "controller tracks its centroid as requested")
    context = CollectingContext()
    out_of_reach.start(0.0, context)
    assert context.events[-1][0] == "warning"
    assert context.events[-1][2]["verdict"]["feasible"] is False


def test_tours_tell_the_verdict_of_each_cluster_and_track_the_centroids(reference_crm):
    controller = MPCController(reference_crm, make_target("hopping", clusters=[1, 3, 1]))
    assert controller.verdict is None
    assert sorted(controller.cluster_verdicts) == [1, 3]
    assert controller.verdict_line == (
        "hopping tour 1-3-1: a steady state of the model inside the cell of 3 (10 from its "
        "centroid); none inside the cell of 1 within |u| ≤ 50; the controller tracks the "
        "centroids as requested")
    np.testing.assert_array_equal(controller.target.reference(), reference_crm.centroids_[1])
    assert controller.target.input_reference() is None
    record = controller.verdict_record()
    assert record["feasible"] is False and record["clusters"]["3"]["feasible"] is True
    json.dumps(record)
    context = CollectingContext()
    controller.start(0.0, context)
    level, message, details = context.events[-1]
    assert (level, message, details["kind"]) == ("info", controller.verdict_line,
                                                 "target_verdict")
    flipper = MPCController(reference_crm, make_target(
        "flipper", flipper=6, then={"kind": "cluster", "cluster": 3}))
    assert list(flipper.cluster_verdicts) == [3]
    assert flipper.verdict_line.startswith("flipper target cluster 3: a steady state")
    assert flipper.verdict_line.endswith("the controller tracks its centroid as requested")


# ------------------------------------------------------------ the summary
def test_summary_measures_both_distances():
    t = np.arange(0.0, 3.0, 0.01)
    requested, admissible = np.array([0.0, 0.0]), np.array([3.0, 4.0])
    X = np.tile(admissible, (len(t), 1))
    target = {"kind": "PointTarget", "point": list(admissible),
              "requested": list(requested), "admissible": list(admissible)}
    mpc = {"t": t, "target": [target] * len(t), "active": np.ones(len(t), bool)}
    figures = control_summary(t, X, np.zeros(len(t)), mpc)
    assert figures["final_distance"] == pytest.approx(0.0)
    assert figures["final_distance_admissible"] == pytest.approx(0.0)
    assert figures["final_distance_requested"] == pytest.approx(5.0)
    assert figures["mean_distance_last_2s_requested"] == pytest.approx(5.0)
    summary = RunSummary("s", "completed", controllers={"controller": {
        **figures, "verdict": {"line": "point target: nearest admissible steady state 5 "
                                       "away at (3, 4), u = (0); the controller holds it"}}})
    text = format_summary(summary)
    assert "feasibility verdict" in text and "point target: nearest admissible" in text
    assert "point (0, 0), held at (3, 4)" in text
    row = next(line for line in text.splitlines() if "distance to requested" in line)
    assert row.split()[-7:] == ["final", "5,", "mean", "last", "2", "s", "5"]
    row = next(line for line in text.splitlines() if "distance to admissible" in line)
    assert row.split()[-7:] == ["final", "0,", "mean", "last", "2", "s", "0"]
    # records without the verdict's points: no such figures
    plain = {"t": t, "target": [{"kind": "PointTarget", "point": [0.0, 0.0]}] * len(t)}
    assert "final_distance_requested" not in control_summary(t, X, np.zeros(len(t)), plain)


def test_summary_measures_residence_after_first_entry():
    t = np.arange(10) * 0.1
    X = np.zeros((10, 2))
    labels = np.array([0, 0, 2, 2, 1, 2, 2, 2, 1, 2])  # enters 2 at sample 2: 6 of 8 after
    cluster_target = {"kind": "ClusterTarget", "point": [0.0, 0.0], "cluster": 2}
    mpc = {"t": t, "target": [cluster_target] * 10, "cluster": labels}
    figures = control_summary(t, X, np.zeros(10), mpc, labels=labels, n_clusters=3)
    assert figures["target_cluster"] == 2
    assert figures["residence_after_entry"] == pytest.approx(6 / 8)
    never = control_summary(t, X, np.zeros(10), {**mpc, "cluster": np.zeros(10)},
                            labels=np.zeros(10, int), n_clusters=3)
    assert never["residence_after_entry"] == 0.0
    # a tour has no single target cluster: no such figure
    tour = [{**cluster_target, "cluster": 1 + (i > 4)} for i in range(10)]
    assert "residence_after_entry" not in control_summary(
        t, X, np.zeros(10), {**mpc, "target": tour}, labels=labels, n_clusters=3)
    text = format_summary(RunSummary("s", "completed", controllers={"controller": figures}))
    assert "residence in cluster 2 after entry" in text


def test_a_model_without_a_verdict_is_tracked_as_requested():
    class Broken(IdentityModel):  # any failure of the verdict is told, never raised
        def encode(self, X):
            raise ValueError("no encoding here")

    controller = MPCController(Broken(lorenz_dynamics()), PointTarget(ref.FIXED_POINT))
    assert controller.verdict is None
    assert controller.verdict_line == (
        "point target: no feasibility verdict (ValueError: no encoding here); the controller "
        "tracks the point as requested")
    np.testing.assert_array_equal(controller.target.reference(), ref.FIXED_POINT)
    context = CollectingContext()
    controller.start(0.0, context)
    assert context.events[-1][0] == "warning"
    assert context.events[-1][2]["verdict"]["line"] == controller.verdict_line
