"""The admissible steady states of a model (issue 26): against models whose steady states are
known analytically, and a CRM fitted to Lorenz data against the true Lorenz system.

Lorenz with its input on ẋ, ``[σ(y−x)+u, x(ρ−z)−y, xy−βz]``, holds exactly the states
``y = x(ρ−z)``, ``z = xy/β`` with ``u = −σ(y−x)``: the curve ``z = ρx²/(β+x²)``,
``y = ρβx/(β+x²)``, parametrised by ``x``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import minimize

from crm_cosim import reference as ref
from crm_cosim.control.steady_state import (
    SteadyStateVerdict,
    admissible_steady_state,
    affine_encoding,
    bounds_text,
    model_cell,
    voronoi_cell,
)
from crm_cosim.errors import ControllerError
from crm_cosim.model.crm import ClusterRegressionModel
from crm_cosim.model.dynamics import PolynomialDynamics

from .helpers import IdentityModel, lorenz_dynamics

#: the model's nearest admissible state may differ from the true system's by this much
#: (features' units; the reference CRM is accurate to ~1e-3 there, the bound is 50x that)
MODEL_TOLERANCE = 0.05


def lorenz_curve(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady states (…, 3) of the true Lorenz system and their inputs, by ``x``."""
    s, r, b = ref.SIGMA, ref.RHO, ref.BETA
    x = np.asarray(x, dtype=float)
    z = r * x ** 2 / (b + x ** 2)
    y = x * (r - z)
    return np.stack([x, y, z], axis=-1), -s * (y - x)


def true_nearest(target: np.ndarray, bound: float) -> tuple[float, np.ndarray]:
    """The nearest holdable state of the true Lorenz system with |u| ≤ bound: scipy's
    SLSQP on the analytic curve, from a grid of starts (independent of CasADi)."""
    def distance2(p: np.ndarray) -> float:
        return float(np.sum((lorenz_curve(p[0])[0] - target) ** 2))

    constraints = [{"type": "ineq", "fun": lambda p: bound - lorenz_curve(p[0])[1]},
                   {"type": "ineq", "fun": lambda p: bound + lorenz_curve(p[0])[1]}]
    best = None
    for x0 in np.linspace(-30.0, 30.0, 61):
        result = minimize(distance2, [x0], method="SLSQP", constraints=constraints,
                          options={"ftol": 1e-14, "maxiter": 500})
        feasible = abs(lorenz_curve(result.x[0])[1]) <= bound + 1e-6
        if result.success and feasible and (best is None or result.fun < best.fun):
            best = result
    assert best is not None
    return float(np.sqrt(best.fun)), lorenz_curve(best.x[0])[0]


@pytest.fixture(scope="module")
def reference_crm() -> ClusterRegressionModel:
    data = ref.lorenz_reference_data()
    return ClusterRegressionModel(n_clusters=10, poly_order=2, random_state=0).fit(
        data.X_train, data.U_train, data.t_train)


# ----------------------------------------------------------------- analytic models
def test_true_lorenz_off_attractor_point_is_5_05_away():
    distance, state = true_nearest(ref.OFF_ATTRACTOR_POINT, 50.0)
    assert distance == pytest.approx(5.05, abs=0.005)  # the figure
    verdict = admissible_steady_state(IdentityModel(lorenz_dynamics()),
                                      ref.OFF_ATTRACTOR_POINT, -50.0, 50.0)
    assert verdict.feasible
    assert verdict.distance == pytest.approx(distance, abs=1e-6)
    np.testing.assert_allclose(verdict.state, state, atol=1e-4)
    assert verdict.input == pytest.approx([-50.0], abs=1e-6)  # the bound holds it
    assert verdict.residual < 1e-8
    assert verdict.message.startswith("point target: nearest admissible steady state 5.05 "
                                      "away at (-11.4, -6.41, 27.4)")


def test_a_held_point_is_its_own_steady_state():
    # the fixed point C- needs no input: distance 0, u = 0
    verdict = admissible_steady_state(lorenz_dynamics(), ref.FIXED_POINT, -50.0, 50.0)
    assert verdict.feasible
    assert verdict.distance == pytest.approx(0.0, abs=1e-7)
    assert verdict.input == pytest.approx([0.0], abs=1e-6)


def test_linear_toy_model_projects_onto_its_steady_segment():
    # ẋ = −x + B u: steady states x = B u, u ∈ [−1, 2] (a segment along B)
    B = np.array([1.0, 2.0])
    dynamics = PolynomialDynamics(
        exponents=np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]]),
        coefficients=np.array([[-1.0, 0.0], [0.0, -1.0], B]),
        input_scale=np.ones(1), input_offset=np.zeros(1), output_matrix=np.eye(2),
        output_offset=np.zeros(2))
    target = np.array([3.0, 1.0])
    verdict = admissible_steady_state(dynamics, target, -1.0, 2.0)
    u = np.clip(B @ target / (B @ B), -1.0, 2.0)
    assert verdict.input == pytest.approx([u], abs=1e-7)
    np.testing.assert_allclose(verdict.state, B * u, atol=1e-7)
    assert verdict.distance == pytest.approx(np.linalg.norm(target - B * u), abs=1e-7)
    # beyond the segment's end: the bound binds
    far = admissible_steady_state(dynamics, [10.0, 20.0], -1.0, 2.0)
    np.testing.assert_allclose(far.state, 2.0 * B, atol=1e-7)
    assert far.message.startswith("point target: nearest admissible steady state")


def test_no_steady_state_within_the_bounds():
    # ẋ = 1 + u has a steady state only at u = −1: none within [0, 1]
    dynamics = PolynomialDynamics(
        exponents=np.array([[0, 0], [0, 1]]), coefficients=np.array([[1.0], [1.0]]),
        input_scale=np.ones(1), input_offset=np.zeros(1), output_matrix=np.eye(1),
        output_offset=np.zeros(1))
    verdict = admissible_steady_state(dynamics, [0.0], 0.0, 1.0)
    assert not verdict.feasible
    assert verdict.state is None and verdict.input is None
    assert verdict.distance == np.inf
    assert verdict.message == "point target: no steady state of the model within 0 ≤ u ≤ 1"
    json.dumps(verdict.to_record())
    assert verdict.to_record()["distance"] is None


def test_a_discrete_map_steady_state_is_its_fixed_point():
    # x⁺ = 0.5 x + u, fixed points x = 2u
    dynamics = PolynomialDynamics(
        exponents=np.array([[1, 0], [0, 1]]), coefficients=np.array([[0.5], [1.0]]),
        input_scale=np.ones(1), input_offset=np.zeros(1), output_matrix=np.eye(1),
        output_offset=np.zeros(1), dt=0.01)
    verdict = admissible_steady_state(dynamics, [3.0], -1.0, 1.0)
    assert verdict.state == pytest.approx([2.0], abs=1e-7)
    assert verdict.input == pytest.approx([1.0], abs=1e-7)


# ----------------------------------------------------------------- the reference CRM
def test_crm_off_attractor_verdict_matches_the_true_system(reference_crm):
    distance, state = true_nearest(ref.OFF_ATTRACTOR_POINT, 50.0)
    data = ref.lorenz_reference_data()
    verdict = admissible_steady_state(reference_crm, ref.OFF_ATTRACTOR_POINT, -50.0, 50.0,
                                      samples=data.X_train)
    assert verdict.feasible
    assert verdict.starts == 1 + 10 + 5
    assert verdict.distance == pytest.approx(distance, abs=MODEL_TOLERANCE)
    np.testing.assert_allclose(verdict.state, state, atol=2 * MODEL_TOLERANCE)
    assert verdict.input == pytest.approx([-50.0], abs=1.0)
    assert 0.0 < verdict.solve_time < 5.0


def test_cell_is_the_models_assignment(reference_crm):
    rng = np.random.default_rng(1)
    low, high = reference_crm.feature_min_, reference_crm.feature_max_
    X = low + (high - low) * rng.uniform(size=(2000, 3))
    labels = reference_crm.assign(X)
    for k in range(reference_crm.n_clusters):
        G, h = model_cell(reference_crm, k)
        inside = np.all(X @ G.T <= h, axis=1)
        np.testing.assert_array_equal(inside, labels == k)
        assert np.all(reference_crm.centroids_[k] @ G.T < h)  # the centroid is inside
    # a margin shrinks the cell
    G, h = model_cell(reference_crm, 0, margin=0.05)
    assert np.all(np.all(X @ G.T <= h, axis=1) <= (labels == 0))


def test_voronoi_cell_of_two_points_is_the_bisector():
    G, h = voronoi_cell(np.array([[0.0, 0.0], [2.0, 0.0]]), 0)
    # 2(c1 − c0)·x ≤ ‖c1‖² − ‖c0‖²  ⟺  4 x₀ ≤ 4
    np.testing.assert_allclose(G, [[4.0, 0.0]])
    np.testing.assert_allclose(h, [4.0])
    G, h = voronoi_cell(np.array([[0.0, 0.0], [2.0, 0.0]]), 0, x_min=[10.0, 0.0],
                        x_range=[2.0, 1.0], margin=0.5)
    # x_n = (x − 10) / 2 ≤ 1 − 0.5  ⟺  x ≤ 11
    assert (h / G[:, 0])[0] == pytest.approx(11.0)


@pytest.mark.parametrize("bound", [50.0, 5.0])
def test_crm_cluster_verdicts_match_the_true_system(reference_crm, bound):
    """Each cluster of the reference CRM as a target: the model's verdict (holdable inside the
    cell or not, and how far from the centroid) against the true Lorenz curve inside the same
    cell with the same bounds."""
    X, u = lorenz_curve(np.linspace(-60.0, 60.0, 600001))
    disagreements = []
    for k in range(reference_crm.n_clusters):
        G, h = model_cell(reference_crm, k)
        holdable = (np.abs(u) <= bound) & np.all(X @ G.T <= h, axis=1)
        centroid = reference_crm.centroids_[k]
        verdict = admissible_steady_state(reference_crm, centroid, -bound, bound, cluster=k)
        assert verdict.cluster == k
        if verdict.feasible != bool(holdable.any()):
            disagreements.append(k)
            continue
        if verdict.feasible:
            true_distance = np.linalg.norm(X[holdable] - centroid, axis=1).min()
            assert verdict.distance == pytest.approx(true_distance, abs=MODEL_TOLERANCE)
            assert np.all(verdict.state @ G.T <= h + 1e-6)
            assert reference_crm.assign(verdict.state) == k
            assert verdict.message.startswith(f"cluster {k}: nearest admissible steady "
                                              "state inside its cell")
        else:
            assert verdict.message == (f"cluster {k}: no steady state of the model inside "
                                       f"its cell within |u| ≤ {bound:g}")
    assert disagreements == []
    # some clusters hold and some do not, at both bounds (the test means something)
    feasible = [admissible_steady_state(reference_crm, reference_crm.centroids_[k], -bound,
                                        bound, cluster=k).feasible for k in (1, 3)]
    assert feasible == [False, True]


# ----------------------------------------------------------------- helpers and errors
def test_affine_encoding_of_the_crm_is_its_encode(reference_crm):
    A, b = affine_encoding(reference_crm, 3)
    X = ref.lorenz_reference_data().X_test[::997]
    np.testing.assert_allclose(X @ A.T + b, reference_crm.encode(X), atol=1e-10)


def test_a_nonlinear_encoding_is_refused():
    class Squares(IdentityModel):
        def encode(self, X):
            return np.asarray(X, dtype=float) ** 2

    with pytest.raises(ControllerError, match="affine encoding"):
        admissible_steady_state(Squares(lorenz_dynamics()), ref.FIXED_POINT, -1.0, 1.0)


def test_wrong_target_size_and_unknown_cluster(reference_crm):
    with pytest.raises(ControllerError, match="2 entries, the model 3 features"):
        admissible_steady_state(reference_crm, [1.0, 2.0], -1.0, 1.0)
    with pytest.raises(ControllerError, match="no cluster 10"):
        admissible_steady_state(reference_crm, ref.FIXED_POINT, -1.0, 1.0, cluster=10)


def test_bounds_text():
    assert bounds_text(np.array([-5.0]), np.array([5.0])) == "|u| ≤ 5"
    assert bounds_text(np.array([-1.0, 0.0]), np.array([1.0, 2.0]), ["a", "b"]) == \
        "|a| ≤ 1, 0 ≤ b ≤ 2"


def test_verdict_is_frozen():
    verdict = admissible_steady_state(lorenz_dynamics(), ref.FIXED_POINT, -50.0, 50.0)
    assert isinstance(verdict, SteadyStateVerdict)
    with pytest.raises(AttributeError):
        verdict.feasible = False  # type: ignore[misc]
    record = verdict.to_record()
    assert json.loads(json.dumps(record)) == record


def test_the_baselines_get_verdicts_too():
    from crm_cosim.model.baselines import DMDc, SINDYc
    from crm_cosim.model.regression import STLSQ

    data = ref.lorenz_reference_data()
    sindy = SINDYc(optimizer=STLSQ(threshold=0.1)).fit(data.X_train, data.U_train,
                                                       data.t_train)
    distance, state = true_nearest(ref.OFF_ATTRACTOR_POINT, 50.0)
    verdict = admissible_steady_state(sindy, ref.OFF_ATTRACTOR_POINT, -50.0, 50.0)
    assert verdict.distance == pytest.approx(distance, abs=MODEL_TOLERANCE)
    np.testing.assert_allclose(verdict.state, state, atol=2 * MODEL_TOLERANCE)
    # DMDc: a linear discrete map (a poor Lorenz model); its steady states are the fixed
    # points of the map, x = A x + B u
    dmdc = DMDc().fit(data.X_train, data.U_train, data.t_train)
    linear = admissible_steady_state(dmdc, ref.OFF_ATTRACTOR_POINT, -50.0, 50.0)
    assert linear.feasible
    dynamics = dmdc.dynamics()
    z = dmdc.encode(linear.state)
    step = dynamics.rhs(z[None], linear.input[None])[0]
    np.testing.assert_allclose(dynamics.output(step), linear.state, atol=1e-6)


def test_two_inputs_and_unbounded_inputs():
    # ẋ = −x + u (two states, two inputs): the steady states are x = u, the input box
    dynamics = PolynomialDynamics(
        exponents=np.eye(4, dtype=int), coefficients=np.vstack([-np.eye(2), np.eye(2)]),
        input_scale=np.ones(2), input_offset=np.zeros(2), output_matrix=np.eye(2),
        output_offset=np.zeros(2))
    boxed = admissible_steady_state(dynamics, [3.0, -0.5], [-1.0, -1.0], [1.0, 1.0])
    np.testing.assert_allclose(boxed.state, [1.0, -0.5], atol=1e-7)
    assert boxed.message.endswith("u = (1, -0.5)")
    free = admissible_steady_state(dynamics, [3.0, -0.5], -np.inf, np.inf)
    assert free.distance == pytest.approx(0.0, abs=1e-7)
    none = admissible_steady_state(dynamics, [3.0, -0.5], [2.0, -1.0], [3.0, 1.0])
    assert none.feasible  # x = u = (2, -0.5)
    assert bounds_text(np.array([2.0, -1.0]), np.array([3.0, 1.0])) == \
        "2 ≤ u1 ≤ 3, |u2| ≤ 1"
