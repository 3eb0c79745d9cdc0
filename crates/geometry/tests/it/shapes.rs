use crate::fd_gradient;
use geometry::{
    Ball, Capsule, ConvexPolygon, ConvexPolyhedron, Cuboid, Error, Flower, Inflated, OrientedMesh,
    Outline, SafetyFunction, SmoothUnion, StarShape, Union,
};
use nalgebra::{Matrix2, Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn flower() -> StarShape {
    StarShape::flower(
        Vector2::new(0.5, -0.25),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.2,
        },
    )
    .unwrap()
}

/// Brute-force signed distance to a closed polygon: nearest edge, sign by crossing number.
fn polygon_sdf(v: &[Vector2<f64>], x: &Vector2<f64>) -> f64 {
    let n = v.len();
    let mut best = f64::INFINITY;
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        let ab = b - a;
        let t = ((x - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        best = best.min((x - (a + t * ab)).norm());
        if (a.y > x.y) != (b.y > x.y) && x.x < a.x + (x.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

#[test]
fn ball_is_exact_signed_distance() {
    let ball = Ball::new(Vector3::new(1.0, 2.0, 3.0), 0.5).unwrap();
    let mut rng = SmallRng::seed_from_u64(1);
    for _ in 0..1000 {
        let x = Vector3::new(
            rng.random_range(-2.0..4.0),
            rng.random_range(-1.0..5.0),
            rng.random_range(0.0..6.0),
        );
        let s = ball.evaluate(&x);
        assert!((s.value - ((x - ball.centre()).norm() - 0.5)).abs() < 1e-14);
        assert!((s.gradient - fd_gradient(&ball, &x)).norm() < 1e-6);
        assert!((s.gradient.norm() - 1.0).abs() < 1e-12);
    }
    // The centre has no gradient: zero by convention.
    assert_eq!(ball.evaluate(ball.centre()).gradient, Vector3::zeros());
}

#[test]
fn star_margin_vanishes_on_boundary_and_has_right_sign_and_gradient() {
    let star = flower();
    let mut rng = SmallRng::seed_from_u64(2);
    for i in 0..360 {
        let phi = i as f64 * std::f64::consts::TAU / 360.0;
        let b = star.boundary_point(phi);
        assert!(star.value(&b).abs() < 1e-12);
        let n = star.boundary_normal(phi);
        // The outward normal is parallel to grad h on the boundary.
        let g = star.evaluate(&b).gradient;
        assert!((g.normalize() - n).norm() < 1e-12);
        assert!(star.value(&(b + 1e-3 * n)) > 0.0 && star.value(&(b - 1e-3 * n)) < 0.0);
    }
    for _ in 0..1000 {
        let x = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        if (x - star.centre()).norm() < 0.05 {
            continue;
        }
        assert!((star.evaluate(&x).gradient - fd_gradient(&star, &x)).norm() < 1e-5);
    }
}

#[test]
fn star_lower_bound_on_ball_holds() {
    let star = flower();
    let mut rng = SmallRng::seed_from_u64(3);
    for _ in 0..200 {
        let c = Vector2::new(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
        let r = rng.random_range(0.01..1.0);
        let bound = star.lower_bound_on_ball(&c, r);
        for _ in 0..50 {
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            let rho = r * rng.random_range(0.0f64..1.0).sqrt();
            let y = c + rho * Vector2::new(a.cos(), a.sin());
            assert!(star.value(&y) >= bound - 1e-12);
        }
    }
}

#[test]
fn star_outline_is_exact_polygon_distance() {
    let star = flower();
    let outline = star.outline(256).unwrap();
    let verts: Vec<_> = (0..256)
        .map(|i| star.boundary_point(std::f64::consts::TAU * i as f64 / 256.0))
        .collect();
    let mut rng = SmallRng::seed_from_u64(4);
    for _ in 0..500 {
        let x = Vector2::new(rng.random_range(-2.0..3.0), rng.random_range(-2.5..2.5));
        assert!((outline.value(&x) - polygon_sdf(&verts, &x)).abs() < 1e-12);
    }
}

#[test]
fn outline_non_convex_exact_inside_and_out() {
    // An L-shape, counter-clockwise.
    let l = [
        Vector2::new(0.0, 0.0),
        Vector2::new(2.0, 0.0),
        Vector2::new(2.0, 1.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(1.0, 2.0),
        Vector2::new(0.0, 2.0),
    ];
    let outline = Outline::new(&l).unwrap();
    let mut rng = SmallRng::seed_from_u64(5);
    let mut inside = 0;
    for _ in 0..2000 {
        let x = Vector2::new(rng.random_range(-1.0..3.0), rng.random_range(-1.0..3.0));
        let exact = polygon_sdf(&l, &x);
        let s = outline.evaluate(&x);
        assert!(
            (s.value - exact).abs() < 1e-12,
            "at {x:?}: {} vs {exact}",
            s.value
        );
        if exact < 0.0 {
            inside += 1;
        }
        if exact.abs() > 1e-3 {
            assert!((s.gradient - fd_gradient(&outline, &x)).norm() < 1e-5);
        }
    }
    assert!(inside > 300);
    // On the surface the gradient is still the outward normal.
    let on_edge = outline.evaluate(&Vector2::new(0.5, 0.0));
    assert!((on_edge.gradient - Vector2::new(0.0, -1.0)).norm() < 1e-6);
}

#[test]
fn convex_polygon_and_rotated_cuboid_agree() {
    let angle: f64 = 0.4;
    let rot = Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos());
    let centre = Vector2::new(1.0, -0.5);
    let half = Vector2::new(0.8, 0.3);
    let cuboid = Cuboid::new(centre, half, rot).unwrap();
    let corners: Vec<_> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(a, b)| centre + rot * Vector2::new(a * half.x, b * half.y))
        .collect();
    let polygon = ConvexPolygon::new(&corners).unwrap();
    let mut rng = SmallRng::seed_from_u64(6);
    for _ in 0..2000 {
        let x = Vector2::new(rng.random_range(-1.0..3.0), rng.random_range(-2.0..1.0));
        let (a, b) = (cuboid.evaluate(&x), polygon.evaluate(&x));
        assert!(
            (a.value - b.value).abs() < 1e-9,
            "{x:?}: {} vs {}",
            a.value,
            b.value
        );
        assert!((a.value - polygon_sdf(&corners, &x)).abs() < 1e-9);
        if a.value.abs() > 1e-6 {
            assert!((a.gradient - b.gradient).norm() < 1e-6);
            assert!((a.gradient - fd_gradient(&cuboid, &x)).norm() < 1e-5);
        }
    }
}

fn cube_mesh(half: f64) -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for i in 0..8u32 {
        let s = |bit: u32| if i & bit != 0 { half } else { -half };
        v.push(Vector3::new(s(1), s(2), s(4)));
    }
    // Faces wound counter-clockwise seen from outside.
    let quads = [
        [0, 2, 3, 1], // z = -h
        [4, 5, 7, 6], // z = +h
        [0, 1, 5, 4], // y = -h
        [2, 6, 7, 3], // y = +h
        [0, 4, 6, 2], // x = -h
        [1, 3, 7, 5], // x = +h
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    (v, t)
}

#[test]
fn oriented_mesh_polyhedron_and_cuboid_agree() {
    let (v, t) = cube_mesh(0.5);
    let mesh = OrientedMesh::new(&v, &t).unwrap();
    let hull = ConvexPolyhedron::new(&v).unwrap();
    let cuboid = Cuboid::axis_aligned(Vector3::zeros(), Vector3::repeat(0.5)).unwrap();
    let mut rng = SmallRng::seed_from_u64(7);
    let mut inside = 0;
    for _ in 0..2000 {
        let x = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let exact = cuboid.value(&x);
        assert!(
            (mesh.value(&x) - exact).abs() < 1e-9,
            "{x:?}: {} vs {exact}",
            mesh.value(&x)
        );
        assert!((hull.value(&x) - exact).abs() < 1e-9);
        if exact < 0.0 {
            inside += 1;
        }
    }
    assert!(inside > 150);
}

#[test]
fn capsule_matches_parry() {
    use parry2d_f64::query::PointQuery;
    let (a, b) = (Vector2::new(-1.0, 0.5), Vector2::new(1.5, -0.5));
    let ours = Capsule::new(a, b, 0.4).unwrap();
    let theirs = parry2d_f64::shape::Capsule::new(a.into(), b.into(), 0.4);
    let mut rng = SmallRng::seed_from_u64(8);
    for _ in 0..1000 {
        let x = Vector2::new(rng.random_range(-2.0..3.0), rng.random_range(-2.0..2.0));
        let p = theirs.project_local_point(x.into(), false);
        let d: Vector2<f64> = p.point.into();
        let sd = if p.is_inside {
            -(x - d).norm()
        } else {
            (x - d).norm()
        };
        assert!((ours.value(&x) - sd).abs() < 1e-12);
        assert!((ours.evaluate(&x).gradient - fd_gradient(&ours, &x)).norm() < 1e-5);
    }
}

#[test]
fn unions_bound_the_hard_minimum() {
    let balls = vec![
        Ball::new(Vector2::new(0.0, 0.0), 0.5).unwrap(),
        Ball::new(Vector2::new(1.2, 0.3), 0.4).unwrap(),
        Ball::new(Vector2::new(-0.7, 1.0), 0.3).unwrap(),
    ];
    let hard = Union::new(balls.clone()).unwrap();
    let soft = SmoothUnion::new(balls.clone(), 20.0).unwrap();
    assert!((soft.error_bound() - 3f64.ln() / 20.0).abs() < 1e-15);
    let mut rng = SmallRng::seed_from_u64(9);
    for _ in 0..1000 {
        let x = Vector2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        let exact = balls
            .iter()
            .map(|b| b.value(&x))
            .fold(f64::INFINITY, f64::min);
        assert_eq!(hard.value(&x), exact);
        assert_eq!(hard.evaluate(&x).value, exact);
        let s = soft.evaluate(&x);
        assert!(s.value <= exact + 1e-12 && s.value >= exact - soft.error_bound() - 1e-12);
        assert!((s.gradient - fd_gradient(&soft, &x)).norm() < 1e-5);
    }
    // Far from a tie the smooth minimum is within rounding of the hard one.
    let far = Vector2::new(0.0, -3.0);
    assert!((soft.value(&far) - hard.value(&far)).abs() < 1e-6);
    // Lower bounds compose.
    let c = Vector2::new(3.0, 3.0);
    assert!((hard.lower_bound_on_ball(&c, 0.1) - (exact_min(&balls, &c) - 0.1)).abs() < 1e-12);
    assert!(soft.lower_bound_on_ball(&c, 0.1) < hard.lower_bound_on_ball(&c, 0.1));
}

fn exact_min(balls: &[Ball<2>], x: &Vector2<f64>) -> f64 {
    balls
        .iter()
        .map(|b| b.value(x))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn inflation_shifts_the_distance() {
    let ball = Ball::new(Vector2::new(1.0, 1.0), 0.5).unwrap();
    let inflated = Inflated::new(ball, 0.1).unwrap();
    let x = Vector2::new(3.0, 1.0);
    assert!((inflated.value(&x) - 1.4).abs() < 1e-14);
    assert_eq!(inflated.evaluate(&x).gradient, ball.evaluate(&x).gradient);
    // A union of heterogeneous shapes through trait objects.
    let shapes: Vec<Box<dyn SafetyFunction<2>>> = vec![Box::new(inflated), Box::new(flower())];
    let u = Union::new(shapes).unwrap();
    assert!((u.value(&x) - inflated.value(&x).min(flower().value(&x))).abs() < 1e-15);
}

#[test]
fn constructors_reject_bad_input() {
    let nan = f64::NAN;
    assert!(matches!(
        Ball::new(Vector2::new(nan, 0.0), 1.0),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        Ball::new(Vector2::zeros(), 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        Ball::new(Vector2::zeros(), f64::INFINITY),
        Err(Error::NotFinite { .. })
    ));
    let bad_flower = Flower {
        mean_radius: 1.0,
        amplitude: 1.2,
        lobes: 3,
        orientation: 0.0,
    };
    assert!(matches!(
        StarShape::flower(Vector2::zeros(), bad_flower),
        Err(Error::RadiusNotPositive { .. })
    ));
    let nan_flower = Flower {
        amplitude: nan,
        ..bad_flower
    };
    assert!(matches!(
        StarShape::flower(Vector2::zeros(), nan_flower),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        ConvexPolygon::new(&[Vector2::zeros(), Vector2::new(1.0, 0.0)]),
        Err(Error::TooFew { .. })
    ));
    assert!(matches!(
        ConvexPolygon::new(&[
            Vector2::zeros(),
            Vector2::new(1.0, 0.0),
            Vector2::new(2.0, 0.0)
        ]),
        Err(Error::Degenerate { .. })
    ));
    let flat = [
        Vector3::zeros(),
        Vector3::x(),
        Vector3::y(),
        Vector3::new(1.0, 1.0, 0.0),
    ];
    assert!(matches!(
        ConvexPolyhedron::new(&flat),
        Err(Error::Degenerate { .. })
    ));
    assert!(matches!(
        Cuboid::axis_aligned(Vector2::zeros(), Vector2::new(1.0, -1.0)),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        Cuboid::new(
            Vector2::zeros(),
            Vector2::repeat(1.0),
            Matrix2::new(1.0, 0.5, 0.0, 1.0)
        ),
        Err(Error::Degenerate { .. })
    ));
    assert!(matches!(
        Capsule::new(Vector2::zeros(), Vector2::x(), -0.1),
        Err(Error::NotPositive { .. })
    ));
    let cw = [
        Vector2::zeros(),
        Vector2::new(0.0, 1.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(1.0, 0.0),
    ];
    assert!(matches!(Outline::new(&cw), Err(Error::BadWinding { .. })));
    let bowtie = [
        Vector2::zeros(),
        Vector2::new(1.0, 0.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(1.0, 1.5),
    ];
    assert!(matches!(
        Outline::new(&bowtie),
        Err(Error::BadWinding { .. })
    ));
    let (v, mut t) = cube_mesh(0.5);
    assert!(matches!(
        OrientedMesh::new(&v, &t[..11]),
        Err(Error::OpenMesh { .. })
    ));
    let flipped: Vec<[u32; 3]> = t.iter().map(|f| [f[0], f[2], f[1]]).collect();
    assert!(matches!(
        OrientedMesh::new(&v, &flipped),
        Err(Error::OpenMesh { .. })
    ));
    t[0][0] = 99;
    assert!(matches!(
        OrientedMesh::new(&v, &t),
        Err(Error::IndexOutOfRange { index: 99, .. })
    ));
    assert!(matches!(
        Union::<Ball<2>>::new(vec![]),
        Err(Error::EmptyUnion)
    ));
    let b = Ball::new(Vector2::zeros(), 1.0).unwrap();
    assert!(matches!(
        SmoothUnion::new(vec![b], 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        Inflated::new(b, -0.1),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        Inflated::new(b, nan),
        Err(Error::NotFinite { .. })
    ));
}
