"""Properties of the filters through Python: the paper's claims on their outputs."""

import numpy as np
import pytest

import dsreach as ds


@pytest.fixture()
def scene():
    spiral = ds.SpiralDs(0.5, 2.0)
    ball = ds.Ball([0.0, -1.2], 0.4)
    return spiral, ball, ds.ClosedFormValue(spiral, ball)


def grid_states():
    xs = np.linspace(-2.0, 2.0, 9)
    x = np.array([[a, b] for a in xs for b in xs])
    return x[ds.Ball([0.0, -1.2], 0.4).h(x)[0] > 0.05]


def test_cbf_on_v_passes_safe_states_and_enforces_the_barrier(scene):
    spiral, ball, value = scene
    f = ds.CbfOnV(value, value_gain=1.0)
    x = grid_states()
    command, correction, status = f.filter(x)
    v, g, _ = value.evaluate(x)
    nominal = spiral.f(x)
    np.testing.assert_allclose(command, nominal + correction, atol=1e-12)
    for i, s in enumerate(status):
        barrier = g[i] @ command[i] + 1.0 * v[i]
        assert barrier >= -1e-9 * (1 + abs(v[i])), (x[i], s, barrier)
        if s == "passthrough":
            assert np.array_equal(command[i], nominal[i])
            assert np.all(correction[i] == 0)
    assert "corrected" in status and "passthrough" in status


def test_stacked_cbf_on_h_modulation_and_nominal(scene):
    spiral, ball, value = scene
    x = grid_states()
    for f in [ds.StackedFilter(value), ds.CbfOnH(spiral, ball, safety_gain=1.0),
              ds.ModulationFilter(spiral, ball), ds.Nominal(spiral, ball),
              ds.LyapunovSlackFilter(value, lyapunov_gain=0.5, slack_weight=10.0)]:
        command, correction, status = f.filter(x)
        assert command.shape == x.shape and len(status) == len(x)
        assert np.isfinite(command).all()
    h, gh = ball.h(x)
    command, _, _ = ds.CbfOnH(spiral, ball, safety_gain=1.0).filter(x)
    assert (np.einsum("ij,ij->i", gh, command) + 1.0 * h >= -1e-9).all()
    command, correction, status = ds.Nominal(spiral, ball).filter(x)
    assert np.all(correction == 0) and set(status) == {"passthrough"}


def test_a_filtered_run_stays_safe_and_reaches_the_goal(scene):
    spiral, ball, value = scene
    f = ds.BarrierFilter([value])
    x0 = [1.5, 0.0]
    assert value(x0) < 0  # the nominal rollout from x0 hits the ball
    nominal = ds.simulate(spiral, ds.Nominal(spiral, ball), x0, step=0.01, duration=10.0,
                          goal_tolerance=0.05, stall_speed=0.01)
    run = ds.simulate(spiral, f, x0, step=0.01, duration=10.0, goal_tolerance=0.05, stall_speed=0.01)
    assert nominal.lowest_safety < 0
    assert run.lowest_safety > 0 and run.reached, run.outcome
    a = run.arrays()
    assert a["states"].shape == (len(run), 2)
    m = ds.metrics(run, nominal, intervention_threshold=1e-3)
    assert m["min_h"] > 0 and m["intervention_rate"] > 0


def test_filters_in_3d():
    lin = ds.LinearDs(-np.eye(3), np.zeros(3))
    values = [ds.ClosedFormValue(lin, ds.Ball([2.0, 0.0, 0.0], 0.5)),
              ds.ClosedFormValue(lin, ds.Box([0.0, 2.0, 0.0], [0.3, 0.3, 0.3]))]
    f = ds.BarrierFilter(values)
    command, correction, status = f.filter([4.0, 0.0, 0.0])
    assert status == "corrected" and command.shape == (3,)
    f.reset()
    command, correction, status = f.filter([0.0, 0.0, 3.0])
    assert status == "passthrough"
    np.testing.assert_array_equal(command, lin.f([0.0, 0.0, 3.0]))
