"""Model Exchange event handling of ModelExchangePlant (state and time events) on a
test-only C FMU (tests/cosim/data/bouncing_ball.c), with both integrators."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.cosim.fmu_plant import ModelExchangePlant, open_fmu_plant
from crm_cosim.cosim.orchestrator import Orchestrator

G, E = 9.81, 0.8  # gravity and restitution of tests/cosim/data/bouncing_ball.xml


def run(path, duration=1.1, step=0.01, **options):
    from tests.cosim.conftest import RecordingObserver

    recorder = RecordingObserver()
    plant = open_fmu_plant(path, "ball", kind="me", **options)
    assert isinstance(plant, ModelExchangePlant)
    with Orchestrator([plant], step, observers=[recorder]) as orchestrator:
        orchestrator.run_phase("drop", duration)
    rows = recorder.array("ball")
    return rows[:, 0], rows[:, 1], rows[:, 2]  # t, h, v


def analytic_bounce(t):
    t_bounce = np.sqrt(2.0 / G)
    v_up = E * G * t_bounce
    tau = t - t_bounce
    return np.where(t < t_bounce, 1.0 - 0.5 * G * t**2, v_up * tau - 0.5 * G * tau**2)


def test_state_event_located_by_cvode(bouncing_ball):
    t, h, v = run(bouncing_ball, integrator="cvode", tolerance=1e-10)
    np.testing.assert_allclose(h, analytic_bounce(t), atol=1e-6)
    assert h.min() > -1e-9                      # never below the floor
    assert h[t > 0.6].max() == pytest.approx(E**2, abs=1e-3)  # rebound height e^2 h0


def test_state_event_handled_at_the_rk4_step_end(bouncing_ball):
    t, h, v = run(bouncing_ball, integrator="rk4", integrator_step=0.001)
    assert h.min() > -5e-3                      # at most one RK4 step below the floor
    np.testing.assert_allclose(h, analytic_bounce(t), atol=2e-2)
    assert h[t > 0.6].max() == pytest.approx(E**2, abs=2e-2)


@pytest.mark.parametrize("integrator", ["cvode", "rk4"])
def test_time_event_hits_its_time_exactly(bouncing_ball, integrator):
    # the kick at t = 0.205 falls inside a communication step: the interval is split there
    own = {"integrator_step": 0.001} if integrator == "rk4" else {"tolerance": 1e-10}
    t, h, v = run(bouncing_ball, duration=0.6, integrator=integrator, **own,
                  parameters={"t_kick": 0.205, "dv": 3.0})
    t_kick = 0.205
    h_kick, v_kick = 1.0 - 0.5 * G * t_kick**2, -G * t_kick + 3.0
    tau = t - t_kick
    expected_h = np.where(t < t_kick, 1.0 - 0.5 * G * t**2,
                          h_kick + v_kick * tau - 0.5 * G * tau**2)
    expected_v = np.where(t < t_kick, -G * t, v_kick - G * tau)
    np.testing.assert_allclose(h, expected_h, atol=1e-8)
    np.testing.assert_allclose(v, expected_v, atol=1e-8)
