"""Single and multiple shooting: the same optimum, warm start and scenario key.

The caps, fallback and failure statuses of both formulations are tested in
``test_mpc.py`` (its fallback tests are parametrised over ``FORMULATIONS``)."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim import reference as ref
from crm_cosim.control import controller as controller_module
from crm_cosim.control.mpc import ClusterMPC

from .helpers import lorenz_dynamics


@pytest.fixture(scope="module")
def reference_crm():
    from crm_cosim.model.crm import ClusterRegressionModel

    data = ref.lorenz_reference_data()
    crm = ClusterRegressionModel(n_clusters=10).fit(data.X_train, data.U_train,
                                                    data.t_train)
    states = data.X_test[:: len(data.X_test) // 40][:40]
    return crm, crm.encode(states)


@pytest.mark.parametrize(("n_p", "n_c", "every"), [(10, 10, 5), (10, 4, 5), (40, 40, 10)])
def test_both_formulations_reach_the_same_optimum(reference_crm, n_p, n_c, every):
    """From the same test-phase states (cold), the same cost to 1e-6 and the same inputs."""
    crm, Z = reference_crm
    single = ClusterMPC(crm, n_p=n_p, n_c=n_c, Ts=0.01)
    multiple = ClusterMPC(crm, n_p=n_p, n_c=n_c, Ts=0.01, formulation="multiple_shooting")
    compared = 0
    for z in Z[::every]:
        single.reset()
        multiple.reset()
        a = single.solve(z, ref.FIXED_POINT)
        b = multiple.solve(z, ref.FIXED_POINT)
        if not (a.success and b.success):
            continue
        compared += 1
        assert b.cost == pytest.approx(a.cost, rel=1e-6)
        np.testing.assert_allclose(b.planned, a.planned, atol=1e-3 * 50.0)
        np.testing.assert_allclose(b.predicted, a.predicted, rtol=1e-5, atol=1e-5)
        # and the reported cost is the objective of the reported plan
        _, cost = single.predict(z, b.planned[:n_c], ref.FIXED_POINT, u_prev=np.zeros(1))
        assert cost == pytest.approx(b.cost, rel=1e-12)
    assert compared >= len(Z[::every]) - 1


def test_multiple_shooting_warm_start_shifts_the_states_and_costates(test_end_state):
    mpc = ClusterMPC(lorenz_dynamics(), n_p=10, n_c=4, formulation="multiple_shooting")
    first = mpc.solve(test_end_state, ref.FIXED_POINT)
    assert first.success
    states = mpc._plan.states
    assert states.shape == (11, mpc.n_reduced + 1)
    lam_g = mpc._lam_g.copy()
    seen = {}
    solver = mpc._solver

    class Spy:
        def __call__(self, **kwargs):
            seen.update(kwargs)
            return solver(**kwargs)

        def stats(self):
            return solver.stats()

    mpc._solver = Spy()
    assert mpc.solve(test_end_state, ref.FIXED_POINT).success
    x0 = seen["x0"]
    moves = first.planned[:4, 0]
    np.testing.assert_array_equal(x0[mpc._u_index].ravel(),
                                  [moves[1], moves[2], moves[3], moves[3]])
    # s_1 … s_10 of the new solve start from s_2 … s_10, s_10 of the last plan
    np.testing.assert_array_equal(x0[mpc._s_index], np.vstack([states[2:], states[-1:]]))
    n_s = mpc.n_reduced + 1
    np.testing.assert_array_equal(seen["lam_g0"], np.concatenate([lam_g[n_s:], lam_g[-n_s:]]))
    assert seen["lam_x0"] is not None


def test_multiple_shooting_cold_start_is_the_rollout_of_the_held_input(test_end_state):
    mpc = ClusterMPC(lorenz_dynamics(), n_p=6, formulation="multiple_shooting")
    mpc.reset(u_prev=[3.0])
    args = mpc._solver_arguments(
        mpc._parameters(test_end_state, mpc.target_trajectory(ref.FIXED_POINT),
                        np.array([3.0])), np.array([3.0]))
    predicted, _ = mpc.predict(test_end_state, np.full((6, 1), 3.0), u_prev=np.array([3.0]))
    states = args["x0"][mpc._s_index]
    np.testing.assert_allclose(states[:, :3] @ mpc.reduced_basis, predicted[1:], rtol=1e-12)
    np.testing.assert_array_equal(states[:, 3], 3.0)
    np.testing.assert_array_equal(args["lbx"][mpc._u_index], -50.0)
    assert np.all(np.isinf(args["lbx"][mpc._s_index]))


def test_formulation_is_recorded_in_the_config():
    mpc = ClusterMPC(lorenz_dynamics(), formulation="multiple_shooting")
    assert mpc.config()["formulation"] == "multiple_shooting"
    assert ClusterMPC(lorenz_dynamics()).config()["formulation"] == "single_shooting"


def test_scenario_key_reaches_the_mpc(monkeypatch):
    """``[controller] formulation`` through the schema, the runner and the factory."""
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.scenario import load_scenario
    from tests.runner.conftest import FIXED_POINT, SHORT

    built = []

    class Recording(ClusterMPC):
        def __post_init__(self) -> None:
            built.append(self.formulation)
            super().__post_init__()

    monkeypatch.setattr(controller_module, "ClusterMPC", Recording)
    scenario = load_scenario(FIXED_POINT, [*SHORT, "controller.formulation='multiple_shooting'",
                                           "controller.unforced_baseline=false"])
    assert scenario.controller.formulation == "multiple_shooting"
    summary = run_scenario(scenario, record=False, quiet=True).summary
    assert built == ["multiple_shooting"]
    solver = summary["controllers"]["controller"]["solver"]
    assert solver["solves"] == 50 and solver["fallbacks"] == 0
