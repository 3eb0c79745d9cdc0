"""Results checked against closed forms, independent of the Rust code."""

import math

import numpy as np
import pytest

import dsreach as ds


def test_ball_signed_distance_and_gradient():
    ball = ds.Ball([1.0, 2.0, -1.0], 0.5)
    x = np.array([[3.0, 2.0, -1.0], [1.0, 2.0, -0.8], [0.0, 0.0, 0.0]])
    h, g = ball.h(x)
    d = np.linalg.norm(x - [1.0, 2.0, -1.0], axis=1)
    np.testing.assert_allclose(h, d - 0.5, rtol=1e-14)
    np.testing.assert_allclose(g, (x - [1.0, 2.0, -1.0]) / d[:, None], rtol=1e-14)


def test_box_and_union_distances():
    box = ds.Box([0.0, 0.0], [1.0, 0.5])
    h, g = box.h([3.0, 0.0])
    assert h == pytest.approx(2.0) and np.allclose(g, [1.0, 0.0])
    h, _ = box.h([2.0, 1.5])
    assert h == pytest.approx(math.hypot(1.0, 1.0))
    h, _ = box.h([0.0, 0.1])
    assert h == pytest.approx(-0.4)  # inside: minus the distance to the nearest face
    ball = ds.Ball([5.0, 0.0], 1.0)
    union = ds.Union([box, ball])
    x = np.array([[3.0, 0.0], [4.5, 0.0], [-2.0, 0.0]])
    np.testing.assert_allclose(union.h(x)[0], np.minimum(box.h(x)[0], ball.h(x)[0]))
    grown = ds.Inflated(ball, 0.25)
    assert grown.h([8.0, 0.0])[0] == pytest.approx(1.75)


def test_linear_ds_velocity_jacobian_and_flow():
    a = np.array([[-1.0, 0.0], [0.0, -3.0]])
    star = np.array([0.5, -0.5])
    lin = ds.LinearDs(a, star)
    x = np.array([[1.0, 2.0], [-1.0, 0.0]])
    np.testing.assert_allclose(lin.f(x), (x - star) @ a.T)
    np.testing.assert_allclose(lin.jacobian(x), np.stack([a, a]))
    np.testing.assert_allclose(lin.flow(x[0], 0.7), star + np.exp(np.diag(a) * 0.7) * (x[0] - star), rtol=1e-12)
    np.testing.assert_allclose(lin.attractor, star)
    assert lin.dim == 2 and lin.has_closed_form


def test_spiral_matches_its_matrix():
    sigma, omega = 0.5, 2.0
    s = ds.SpiralDs(sigma, omega)
    x = np.array([0.3, -1.1])
    f = s.f(x)
    j = s.jacobian(x)
    np.testing.assert_allclose(f, j @ x, atol=1e-14)
    eig = np.linalg.eigvals(j)
    np.testing.assert_allclose(sorted(eig.real), [-sigma, -sigma], atol=1e-12)
    np.testing.assert_allclose(sorted(abs(eig.imag)), [omega, omega], atol=1e-12)
    assert s.decay_rate == pytest.approx(2 * sigma)  # alpha_L = 2 sigma with P = I


def test_value_on_a_straight_line_into_the_attractor():
    # x_dot = -x runs straight to the origin. A ball on the path: V is h at the ball's centre,
    # -r (the path crosses the centre), tau* = ln(3 / 1.5) s. A ball beside the path at
    # distance 1: V = 1 - r, attained where the path passes the centre's abscissa.
    lin = ds.LinearDs(-np.eye(2), np.zeros(2))
    on_path = ds.ClosedFormValue(lin, ds.Ball([1.5, 0.0], 0.5))
    v, g, t = on_path.evaluate([3.0, 0.0])
    assert v == pytest.approx(-0.5, abs=1e-7)
    assert t == pytest.approx(math.log(2.0), abs=1e-6)
    beside = ds.ClosedFormValue(lin, ds.Ball([1.5, 1.0], 0.5))
    v, g, t = beside.evaluate([3.0, 0.0])
    assert v == pytest.approx(0.5, abs=1e-7)
    assert t == pytest.approx(math.log(2.0), abs=1e-6)
    # grad V against finite differences.
    eps = 1e-6
    fd = [(beside([3.0 + eps, 0.0]) - beside([3.0 - eps, 0.0])) / (2 * eps),
          (beside([3.0, eps]) - beside([3.0, -eps])) / (2 * eps)]
    np.testing.assert_allclose(g, fd, atol=1e-5)
    # Rollout and closed form agree on the same problem.
    rv = ds.RolloutValue(lin, ds.Ball([1.5, 1.0], 0.5)).evaluate([3.0, 0.0])[0]
    assert rv == pytest.approx(0.5, abs=1e-6)


def test_value_grid_matches_pointwise_evaluation():
    spiral = ds.SpiralDs(0.5, 2.0)
    value = ds.ClosedFormValue(spiral, ds.Ball([0.0, -1.2], 0.4))
    xs, ys, v = ds.value_grid(value, (-2.0, 2.0), (-2.0, 2.0), 9, 7)
    assert xs.shape == (9,) and ys.shape == (7,) and v.shape == (7, 9)
    for j in (0, 3, 6):
        for i in (0, 4, 8):
            assert v[j, i] == pytest.approx(value([xs[i], ys[j]]), abs=1e-12)
    assert (v < 0).any() and (v > 0).any()
