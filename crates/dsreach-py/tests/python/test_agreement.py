"""The Python results agree with the Rust results on the same inputs (tests/reference.json,
written and checked by the Rust test tests/it)."""

import numpy as np
import pytest

import dsreach as ds

RTOL = 1e-12


def close(a, b):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=RTOL, atol=RTOL)


def check_values(value, case):
    x = np.array(case["states"])
    v, g, t = value.evaluate(x)
    close(v, case["values"])
    close(g, case["gradients"])
    close(t, case["times"])
    # One state at a time gives the same as the batch.
    for i, xi in enumerate(x):
        vi, gi, ti = value.evaluate(xi)
        assert isinstance(vi, float)
        close(vi, case["values"][i])
        close(gi, case["gradients"][i])
        close(ti, case["times"][i])


def spiral_ball():
    return ds.SpiralDs(0.5, 2.0), ds.Ball([0.0, -1.2], 0.4)


def test_closed_form_value_on_the_spiral(reference):
    spiral, ball = spiral_ball()
    check_values(ds.ClosedFormValue(spiral, ball), reference["spiral_ball_closed_form"])


def test_softmin_value_on_the_spiral(reference):
    spiral, ball = spiral_ball()
    check_values(ds.SoftminValue(spiral, ball, 200, 100.0), reference["spiral_ball_softmin"])


def test_rollout_value_on_the_spiral(reference):
    spiral, ball = spiral_ball()
    check_values(ds.RolloutValue(spiral, ball), reference["spiral_ball_rollout"])


def test_value_function_call_matches_the_classes(reference):
    spiral, ball = spiral_ball()
    case = reference["spiral_ball_closed_form"]
    v, g, t = ds.value(spiral, ball, np.array(case["states"]))
    close(v, case["values"])
    v, g, t = ds.value(spiral, [ball], np.array(case["states"]), method="rollout")
    close(v, reference["spiral_ball_rollout"]["values"])


def linear3():
    a = np.array([[-1.0, 0.5, 0.0], [-0.5, -1.0, 0.0], [0.0, 0.0, -2.0]])
    return ds.LinearDs(a, np.zeros(3)), ds.Capsule([1.0, 0.0, 0.5], [1.0, 1.0, 0.5], 0.2)


def test_closed_form_value_in_3d(reference):
    lin, capsule = linear3()
    check_values(ds.ClosedFormValue(lin, capsule), reference["linear3_capsule"])
    case = reference["linear3_capsule_h"]
    h, g = capsule.h(np.array(case["states"]))
    close(h, case["values"])
    close(g, case["gradients"])


def test_lpvds_from_our_json(reference, fixture_text):
    lpv = ds.LpvDs.from_json(fixture_text("lpvds_jshape.json"))
    case = reference["lpv_f"]
    x = np.array(case["states"])
    close(lpv.f(x), case["velocities"])
    close(lpv.jacobian(x), case["jacobians"])
    close(lpv.decay_rate, case["decay_rate"])
    assert lpv.components == 14
    # The JSON round trip gives the same model.
    again = ds.LpvDs.from_json(lpv.to_json())
    close(again.f(x), case["velocities"])


def test_rollout_value_on_the_lpvds(reference, fixture_text):
    lpv = ds.LpvDs.from_json(fixture_text("lpvds_jshape.json"))
    value = ds.RolloutValue(lpv, ds.Ball([-0.012, -0.008], 0.004), eta=1e-3)
    check_values(value, reference["lpv_rollout"])


def test_stable_node_from_its_weights(reference, fixture_text):
    node = ds.StableNode(fixture_text("node_jshape.json"))
    case = reference["node_f"]
    close(node.f(np.array(case["states"])), case["velocities"])
    close(node.decay_rate, case["decay_rate"])
    assert not node.has_closed_form


def test_default_filter_ticks(reference):
    lin = ds.LinearDs(-np.eye(2), np.zeros(2))
    near = ds.ClosedFormValue(lin, ds.Ball([2.0, 0.0], 0.5))
    far = ds.ClosedFormValue(lin, ds.Ball([-2.0, 1.0], 0.4))
    f = ds.BarrierFilter([near, far])
    case = reference["barrier_ticks"]
    command, correction, status = f.filter(np.array(case["states"]))
    close(command, case["commands"])
    close(correction, case["corrections"])
    assert status == case["statuses"]
    # The same ticks one by one, after a reset, give the same (the memory carries over).
    f.reset()
    for i, x in enumerate(case["states"]):
        c, u, s = f.filter(x)
        close(c, case["commands"][i])
        assert s == case["statuses"][i]
