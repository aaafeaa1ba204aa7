"""Single and multiple shooting: the same optimum, warm start and scenario key.

The caps, fallback and failure statuses of both formulations are tested in
``test_mpc.py`` (its fallback tests are parametrised over ``FORMULATIONS``)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from crm_cosim import reference as ref
from crm_cosim import toolchain
from crm_cosim.control import compiled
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
    single = ClusterMPC(crm, n_p=n_p, n_c=n_c, period=0.01)
    multiple = ClusterMPC(crm, n_p=n_p, n_c=n_c, period=0.01, formulation="multiple_shooting")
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
                        np.array([3.0]), np.zeros(1)), np.array([3.0]))
    predicted, _ = mpc.predict(test_end_state, np.full((6, 1), 3.0), u_prev=np.array([3.0]))
    states = args["x0"][mpc._s_index]
    np.testing.assert_allclose(states[:, :3] @ mpc.reduced_basis, predicted[1:], rtol=1e-12)
    np.testing.assert_array_equal(states[:, 3], 3.0)
    np.testing.assert_array_equal(args["lbx"][mpc._u_index], -50.0)
    assert np.all(np.isinf(args["lbx"][mpc._s_index]))


def test_formulation_is_recorded_in_the_config():
    mpc = ClusterMPC(lorenz_dynamics(), formulation="multiple_shooting", jit=False)
    assert mpc.config()["formulation"] == "multiple_shooting"
    assert ClusterMPC(lorenz_dynamics()).config()["formulation"] == "single_shooting"


@pytest.mark.parametrize(("n_p", "formulation", "jit"),
                         [(10, "single_shooting", False), (19, "single_shooting", False),
                          (20, "multiple_shooting", True)])
def test_auto_takes_multiple_shooting_from_n_p_20_and_compiles_only_it(
        monkeypatch, n_p, formulation, jit):
    """The default: the faster formulation for the horizon (bench_mpc_horizon.py), and
    compiling only where the code does not grow with n_p."""
    monkeypatch.setattr(ClusterMPC, "_make_solver", lambda self, nlp: None)
    mpc = ClusterMPC(lorenz_dynamics(), n_p=n_p)
    assert (mpc.formulation, mpc.jit) == (formulation, jit)
    assert mpc.config()["formulation"] == formulation
    assert ClusterMPC(lorenz_dynamics(), n_p=n_p, jit=False).jit is False


needs_compiler = pytest.mark.skipif(
    toolchain.c_compiler() is None, reason="no C compiler (cc or gcc) to compile the MPC's NLP")


@pytest.fixture()
def compiles(monkeypatch, tmp_path):
    """An empty cache of compiled code, and the list of the compiles into it."""
    monkeypatch.setenv("CRM_COSIM_CACHE_DIR", str(tmp_path))
    original, done = compiled._compile, []

    def counting(command, source, folder):
        done.append(len(source))
        return original(command, source, folder)

    monkeypatch.setattr(compiled, "_compile", counting)
    return done


@needs_compiler
def test_compiled_multiple_shooting_is_cached_and_plans_as_the_interpreted(
        reference_crm, compiles, tmp_path, monkeypatch):
    crm, Z = reference_crm
    monkeypatch.chdir(tmp_path)  # CasADi writes its code here: nothing may stay
    options = {"n_p": 20, "period": 0.01, "formulation": "multiple_shooting"}
    interpreted = ClusterMPC(crm, jit=False, **options)
    first = ClusterMPC(crm, **options)
    assert first.jit_active and len(compiles) == 1
    libraries = list((tmp_path / "mpc").glob("nlp-*.so"))
    assert len(libraries) == 1
    again = ClusterMPC(crm, **options)
    assert again.jit_active and len(compiles) == 1  # loaded, not compiled
    for z in Z[::10]:
        results = [mpc.solve(z, ref.FIXED_POINT) for mpc in (interpreted, first, again)]
        assert all(r.success for r in results)
        # compiled and interpreted code round differently: the same optimum, not the bits
        assert results[1].cost == pytest.approx(results[0].cost, rel=1e-9)
        np.testing.assert_allclose(results[1].planned, results[0].planned, atol=1e-6)
        np.testing.assert_array_equal(results[2].planned, results[1].planned)
    # a time cap (a Python callback in the solver's options) uses the same library
    capped = ClusterMPC(crm, max_time=1.0, **options)
    assert capped.jit_active and len(compiles) == 1
    assert capped.solve(Z[0], ref.FIXED_POINT).success
    # another weight is other code
    ClusterMPC(crm, R_u=2e-3, **options)
    assert len(compiles) == 2
    # a damaged library is compiled again and replaced (in another cache folder: this
    # process has the first one loaded, and a loaded library must not be overwritten)
    monkeypatch.setenv("CRM_COSIM_CACHE_DIR", str(tmp_path / "other"))
    damaged = tmp_path / "other" / "mpc" / libraries[0].name
    damaged.parent.mkdir(parents=True)
    damaged.write_bytes(b"not a shared library")
    repaired = ClusterMPC(crm, **options)
    assert repaired.jit_active and len(compiles) == 3
    assert damaged.read_bytes()[:4] == b"\x7fELF"
    assert repaired.solve(Z[0], ref.FIXED_POINT).success
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mpc", "other"]


@needs_compiler
def test_a_cache_that_cannot_be_written_costs_only_the_compile(compiles, tmp_path,
                                                               test_end_state):
    (tmp_path / "mpc").write_text("a file where the folder should be")
    for expected in (1, 2):
        mpc = ClusterMPC(lorenz_dynamics(), n_p=6, formulation="multiple_shooting")
        assert mpc.jit_active and len(compiles) == expected
        assert mpc.solve(test_end_state, ref.FIXED_POINT).success


def test_the_cache_keeps_the_most_recently_used_libraries(monkeypatch, tmp_path):
    monkeypatch.setattr(compiled, "KEEP", 2)
    for age, name in enumerate(["newest", "middle", "oldest"]):
        path = tmp_path / f"nlp-{name}.so"
        path.write_text(name)
        os.utime(path, (1e9 - age * 100, 1e9 - age * 100))
    (tmp_path / "other.txt").write_text("not ours")
    compiled._prune(tmp_path)
    assert sorted(f.name for f in tmp_path.iterdir()) == \
        ["nlp-middle.so", "nlp-newest.so", "other.txt"]


def test_scenario_key_reaches_the_mpc(monkeypatch):
    """``[controller] formulation`` through the schema and the runner into the MPC's
    settings."""
    from crm_cosim.runner.run import run_scenario
    from crm_cosim.scenario import load_scenario
    from tests.runner.conftest import FIXED_POINT, SHORT

    built = []

    class Recording(ClusterMPC):
        def __init__(self, model, settings=None, **changes) -> None:
            built.append(settings.formulation)
            super().__init__(model, settings, **changes)

    monkeypatch.setattr(controller_module, "ClusterMPC", Recording)
    scenario = load_scenario(FIXED_POINT, [*SHORT, "controller.formulation='multiple_shooting'",
                                           "controller.unforced_baseline=false"])
    assert scenario.controller.formulation == "multiple_shooting"
    summary = run_scenario(scenario, record=False, quiet=True).summary
    assert built == ["multiple_shooting"]
    solver = summary.controllers["controller"]["solver"]
    assert solver["solves"] == 50 and solver["fallbacks"] == 0
