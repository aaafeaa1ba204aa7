"""The compiled coupling (native.py): the numpy path's results to round-off, and fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.builtin.plate import native
from crm_cosim.builtin.plate.solver import PlateFlow

needs_compiler = pytest.mark.skipif(native.library() is None, reason="no working C compiler")


def _pair(jet: str, **extra) -> tuple[PlateFlow, PlateFlow]:
    common = {"cells_per_chord": 16, "collision": "cumulant", "structure": "flexible",
              "threads": 1, "jet": jet, **extra}
    compiled, plain = PlateFlow(**common), PlateFlow(**common)
    plain.native_coupling = False
    assert compiled.native_coupling and not plain.native_coupling
    for flow in (compiled, plain):
        flow.set_jet(1.5)
    return compiled, plain


@needs_compiler
@pytest.mark.parametrize("jet", ["momentum_source", "velocity"])
def test_compiled_coupling_agrees_with_numpy_to_round_off(jet):
    compiled, plain = _pair(jet)
    for _ in range(4):
        compiled.step(60)
        plain.step(60)
        np.testing.assert_allclose(compiled.filament.theta, plain.filament.theta,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(compiled.filament.omega, plain.filament.omega,
                                   rtol=0, atol=1e-13)
        scale = np.abs(plain._force).max()
        np.testing.assert_allclose(compiled._force, plain._force, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(compiled._src, plain._src, rtol=0, atol=1e-12)
        np.testing.assert_allclose(compiled.raw_forces, plain.raw_forces, rtol=0, atol=1e-10)
    np.testing.assert_allclose(compiled.jet_force, plain.jet_force, rtol=1e-10, atol=1e-14)


@needs_compiler
def test_lapack_and_own_lu_agree():
    compiled, plain = _pair("velocity", segments=12)  # fewer segments than markers
    plain._native = native.NativeCoupling(native.library(), plain.filament, plain._marker_map,
                                          plain._weight, plain._ib.spacing,
                                          lapack=True)
    assert plain._native.lapack and not compiled._native.lapack
    compiled.step(100)
    plain.step(100)
    np.testing.assert_allclose(compiled.filament.theta, plain.filament.theta, rtol=0,
                               atol=1e-12)


@needs_compiler
def test_switching_paths_mid_run_and_restoring_state_is_exact():
    compiled, _ = _pair("momentum_source")
    compiled.step(50)
    state = compiled.get_state()
    compiled.native_coupling = False
    compiled.step(20)
    compiled.native_coupling = True
    compiled.step(30)
    first = (compiled.filament.theta.copy(), compiled._src.copy())
    compiled.set_state(state)
    compiled.native_coupling = False
    compiled.step(20)
    compiled.native_coupling = True
    compiled.step(30)
    np.testing.assert_array_equal(compiled.filament.theta, first[0])
    np.testing.assert_array_equal(compiled._src, first[1])


def test_no_compiler_means_the_numpy_path(monkeypatch, tmp_path):
    assert native.compile_library(compiler="/nonexistent/cc", directory=tmp_path) is None
    assert native.compile_library(compiler="false", directory=tmp_path) is None  # fails
    assert native.compile_library("this is not C", directory=tmp_path) is None
    monkeypatch.setattr(native, "library", lambda: None)
    flow = PlateFlow(cells_per_chord=16, collision="cumulant", structure="flexible",
                     threads=1)
    assert not flow.native_coupling
    flow.native_coupling = True  # a request that cannot be met
    assert not flow.native_coupling
    flow.step(5)
    assert np.all(np.isfinite(flow.raw_forces))


def test_the_environment_switch_turns_the_compiled_path_off(monkeypatch):
    monkeypatch.setenv("CRM_COSIM_PLATE_NATIVE", "0")
    native.library.cache_clear()
    try:
        assert native.library() is None
    finally:
        monkeypatch.delenv("CRM_COSIM_PLATE_NATIVE")
        native.library.cache_clear()


@needs_compiler
def test_library_is_cached_under_the_hash_of_its_source(tmp_path):
    first = native.compile_library(directory=tmp_path)
    assert first is not None
    files = sorted(tmp_path.glob("plate_coupling_*.so"))
    assert len(files) == 1
    assert native.compile_library(directory=tmp_path) is not None  # loads the cached one
    assert sorted(tmp_path.glob("plate_coupling_*.so")) == files
    assert native.compile_library(native.C_SOURCE + "\n/* changed */\n",
                                  directory=tmp_path) is not None
    assert len(list(tmp_path.glob("plate_coupling_*.so"))) == 2


def test_single_precision_keeps_the_numpy_path():
    flow = PlateFlow(cells_per_chord=16, collision="cumulant", structure="flexible",
                     threads=1, precision="single")
    assert not flow.native_coupling
    assert not PlateFlow(cells_per_chord=16, structure="rigid", threads=1).native_coupling
