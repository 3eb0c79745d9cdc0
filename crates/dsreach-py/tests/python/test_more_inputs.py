"""The obstacles, DS inputs and datasets not covered by the agreement cases, checked against
independent computations in numpy."""

import json
import math
import os

import numpy as np
import pytest

import dsreach as ds
from conftest import data_dir

LPVDS_OUTPUT = {
    # The public Python lpvds package's output format (K, M, Prior, Mu, Sigma, A, attractor, P).
    "K": 2, "M": 2, "Prior": [0.3, 0.7],
    "Mu": [[-0.05, 0.02], [0.03, -0.01]],
    "Sigma": [[[4e-4, 1e-4], [1e-4, 3e-4]], [[2e-4, 0.0], [0.0, 5e-4]]],
    "A": [[[-1.0, 2.0], [-2.0, -1.0]], [[-2.0, 0.5], [0.0, -1.0]]],
    "attractor": [0.0, 0.0],
}


def lpv_velocity_numpy(doc, x):
    """sum_k gamma_k(x) A_k (x - x*) with the GMM posteriors computed here (Sec. "LPV-DS")."""
    x = np.asarray(x, dtype=float)
    star = np.asarray(doc["attractor"])
    w = []
    for prior, mu, sigma in zip(doc["Prior"], doc["Mu"], doc["Sigma"]):
        d = x - np.asarray(mu)
        s = np.asarray(sigma)
        w.append(prior * math.exp(-0.5 * d @ np.linalg.solve(s, d)) / math.sqrt(np.linalg.det(2 * math.pi * s)))
    gamma = np.asarray(w) / sum(w)
    return sum(g * np.asarray(a) @ (x - star) for g, a in zip(gamma, doc["A"]))


def test_lpvds_from_the_python_lpvds_output():
    doc = dict(LPVDS_OUTPUT, P=[[1.0, 0.0], [0.0, 1.0]])
    imported = ds.LpvDs.from_lpvds_json(json.dumps(doc))
    assert imported.components == 2 and imported.decay_rate > 0
    direct = ds.LpvDs(doc["Prior"], doc["Mu"], doc["Sigma"], doc["A"], doc["attractor"], doc["P"])
    x = np.array([[-0.04, 0.03], [0.02, -0.02], [0.0, 0.01]])
    np.testing.assert_array_equal(imported.f(x), direct.f(x))
    for xi, fi in zip(x, imported.f(x)):
        np.testing.assert_allclose(fi, lpv_velocity_numpy(doc, xi), rtol=1e-10, atol=1e-14)
    # Without P a common Lyapunov matrix is searched for, and the model is certified.
    searched = ds.LpvDs.from_lpvds_json(json.dumps(LPVDS_OUTPUT))
    np.testing.assert_allclose(searched.f(x), imported.f(x), rtol=1e-12)
    assert searched.decay_rate > 0


def central_jacobian(f, x, eps=1e-6):
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = eps
        cols.append((f(x + e) - f(x - e)) / (2 * eps))
    return np.stack(cols, axis=1)


def test_node_and_lpvds_jacobians_against_finite_differences(fixture_text):
    for model in [ds.StableNode(fixture_text("node_jshape.json")),
                  ds.LpvDs.from_json(fixture_text("lpvds_jshape.json"))]:
        for x in [np.array([0.018, 0.024]), np.array([-0.02, 0.01])]:
            # The LPV-DS posteriors switch over millimetres: the truncation error of a central
            # difference is eps^2 |f'''| (7e-5 at eps = 1e-6 here), so eps = 1e-7.
            fd = central_jacobian(model.f, x, eps=1e-7)
            np.testing.assert_allclose(model.jacobian(x), fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())


def test_star_shape_radial_margin():
    c = np.array([0.5, -0.5])
    star = ds.StarShape(c, mean_radius=1.0, amplitude=0.2, lobes=5, orientation=0.3)
    phi = np.linspace(0.0, 2 * np.pi, 13)
    r = 1.0 + 0.2 * np.cos(5 * (phi - 0.3))
    for scale, sign in [(1.0, 0.0), (1.5, 1.0), (0.5, -1.0)]:
        x = c + (scale * r)[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        h, _ = star.h(x)
        # h = ||x - c|| - r(phi): (scale - 1) r(phi).
        np.testing.assert_allclose(h, (scale - 1.0) * r, atol=1e-12)
        assert (np.sign(np.round(h, 12)) == sign).all()


def test_convex_polygon_and_polyhedron_equal_the_boxes():
    square = ds.ConvexPolygon([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 0.5]])
    box = ds.Box([0.0, 0.0], [1.0, 1.0])
    x = np.random.default_rng(3).uniform(-3.0, 3.0, (200, 2))
    np.testing.assert_allclose(square.h(x)[0], box.h(x)[0], atol=1e-9)
    corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-0.5, 0.5)], float)
    cube = ds.ConvexPolyhedron(corners)
    box3 = ds.Box([0.0, 0.0, 0.0], [1.0, 1.0, 0.5])
    x3 = np.random.default_rng(4).uniform(-3.0, 3.0, (200, 3))
    np.testing.assert_allclose(cube.h(x3)[0], box3.h(x3)[0], atol=1e-9)
    # A rotated box: the rotation's columns are the box axes.
    t = 0.4
    rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    turned = ds.Box([0.0, 0.0], [1.0, 0.5], rotation=rot)
    local = x @ rot  # coordinates along the box axes
    np.testing.assert_allclose(turned.h(x)[0], ds.Box([0.0, 0.0], [1.0, 0.5]).h(local)[0], atol=1e-12)


def test_smooth_union_lies_below_the_hard_min_within_its_bound():
    members = [ds.Ball([1.0, 0.0], 0.5), ds.Ball([-1.0, 0.5], 0.3), ds.Capsule([0.0, -1.0], [1.0, -1.5], 0.2)]
    beta = 20.0
    smooth = ds.SmoothUnion(members, beta)
    hard = ds.Union(members)
    x = np.random.default_rng(5).uniform(-2.0, 2.0, (300, 2))
    hs, hh = smooth.h(x)[0], hard.h(x)[0]
    np.testing.assert_allclose(hh, np.min([m.h(x)[0] for m in members], axis=0), atol=1e-12)
    assert (hs <= hh + 1e-12).all() and (hs >= hh - math.log(3) / beta - 1e-12).all()


def test_load_clfd(tmp_path):
    d = data_dir()
    if not (d / "clfd" / "pouring.npy").is_file():
        if os.environ.get("DSREACH_REQUIRE_DATA") == "1":
            pytest.fail(f"CLFD pouring missing under {d} and DSREACH_REQUIRE_DATA=1")
        pytest.skip(f"CLFD data not found under {d} (set DSREACH_DATA_DIR)")
    demos = ds.load_clfd("pouring", data_dir=str(d))
    assert len(demos) > 0
    for demo in demos:
        p, q = demo["positions"], demo["orientations"]
        assert p.shape[1] == 3 and q.shape == (p.shape[0], 4)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    with pytest.raises(ds.DatasetError):
        ds.load_clfd("no-such-task", data_dir=str(tmp_path))
