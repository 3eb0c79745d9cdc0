//! The bounds the minimum search relies on (docs/math.md, "Minimum search"): on random balls,
//! `lower_bound_on_ball` is below h at every sampled point, and where `curvature_on_ball` answers,
//! the gradient bound and the weak-convexity inequality
//! h(z) >= h(y) + g(y) . (z - y) - (c / 2) ||z - y||^2 hold for sampled pairs.

use geometry::{
    Ball, Capsule, ConvexPolygon, ConvexPolyhedron, Cuboid, Flower, Inflated, SafetyFunction,
    SmoothUnion, StarShape, Union,
};
use nalgebra::{SVector, Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};

/// A uniform point of the ball B(c, r).
fn in_ball<const N: usize>(rng: &mut SmallRng, c: &SVector<f64, N>, r: f64) -> SVector<f64, N> {
    loop {
        let u = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        if u.norm() <= 1.0 {
            return c + u * r;
        }
    }
}

/// Checks both bounds of `h` on 400 random balls in a box of half-width `region`, and returns how
/// many balls had a curvature bound (so that a test can insist it is not vacuous).
fn check_bounds<const N: usize>(h: &impl SafetyFunction<N>, region: f64, seed: u64) -> usize {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut bounded_balls = 0;
    for _ in 0..400 {
        let c = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-region..region));
        let r = 10f64.powf(rng.random_range(-3.0..0.3));
        let lower = h.lower_bound_on_ball(&c, r);
        let curvature = h.curvature_on_ball(&c, r);
        bounded_balls += usize::from(curvature.is_some());
        for _ in 0..40 {
            let (y, z) = (in_ball(&mut rng, &c, r), in_ball(&mut rng, &c, r));
            let (sy, sz) = (h.evaluate(&y), h.evaluate(&z));
            assert!(
                sy.value >= lower - 1e-12,
                "h({y:?}) = {} below the ball bound {lower}",
                sy.value
            );
            if let Some(b) = curvature {
                assert!(sy.gradient.norm() <= b.gradient * (1.0 + 1e-12) + 1e-12);
                let model = sy.value + sy.gradient.dot(&(z - y))
                    - 0.5 * b.concavity * (z - y).norm_squared();
                assert!(
                    sz.value >= model - 1e-12 * (1.0 + sz.value.abs()),
                    "h(z) = {} below the weak-convexity model {model} (concavity {})",
                    sz.value,
                    b.concavity
                );
            }
        }
    }
    bounded_balls
}

#[test]
fn convex_shapes_are_convex_on_every_ball() {
    let ball = Ball::new(Vector3::new(0.2, -0.1, 0.3), 0.4).unwrap();
    assert_eq!(check_bounds(&ball, 1.5, 1), 400);
    let capsule = Capsule::new(Vector2::new(-0.5, 0.0), Vector2::new(0.5, 0.2), 0.3).unwrap();
    assert_eq!(check_bounds(&capsule, 1.5, 2), 400);
    let cuboid = Cuboid::axis_aligned(Vector3::zeros(), Vector3::new(0.3, 0.5, 0.2)).unwrap();
    assert_eq!(check_bounds(&cuboid, 1.5, 3), 400);
    let polygon = ConvexPolygon::new(&[
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.1),
        Vector2::new(0.6, 0.9),
        Vector2::new(-0.2, 0.5),
    ])
    .unwrap();
    assert_eq!(check_bounds(&polygon, 2.0, 4), 400);
    let polyhedron = ConvexPolyhedron::new(&[
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
    ])
    .unwrap();
    assert_eq!(check_bounds(&polyhedron, 2.0, 5), 400);
}

#[test]
fn stars_and_combinations_keep_their_bounds() {
    let star = StarShape::flower(
        Vector2::new(0.5, -0.25),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.2,
        },
    )
    .unwrap();
    assert!(check_bounds(&star, 2.5, 6) > 250);
    let balls = [
        Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap(),
        Ball::new(Vector2::new(0.6, 0.1), 0.2).unwrap(),
    ];
    let union = Union::new(balls.to_vec()).unwrap();
    assert!(check_bounds(&union, 1.5, 7) > 150);
    let smooth = SmoothUnion::new(balls.to_vec(), 20.0).unwrap();
    assert_eq!(check_bounds(&smooth, 1.5, 8), 400);
    let inflated = Inflated::new(balls[0], 0.1).unwrap();
    assert_eq!(check_bounds(&inflated, 1.5, 9), 400);
}

#[test]
fn the_star_ball_bound_tightens_as_the_ball_shrinks() {
    // Unlike rho - radius - r_max, the bound tends to h(c) as the radius goes to 0.
    let star = StarShape::flower(
        Vector2::zeros(),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.0,
        },
    )
    .unwrap();
    let c = Vector2::new(0.0, 1.2); // phi = pi/2: r = 1.3, h = -0.1
    let h = star.value(&c);
    for r in [1e-2, 1e-4, 1e-6] {
        let gap = h - star.lower_bound_on_ball(&c, r);
        assert!(gap >= 0.0 && gap < 3.0 * r, "radius {r}: gap {gap}");
    }
}

#[test]
fn where_h_bends_down_without_limit_there_is_no_bound() {
    // The star's centre, where rho - r(phi) has no weak-convexity constant.
    let star = StarShape::flower(
        Vector2::zeros(),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.0,
        },
    )
    .unwrap();
    assert!(star
        .curvature_on_ball(&Vector2::new(0.01, 0.0), 0.1)
        .is_none());
    // Two balls whose regions of influence meet: the hard union's concave kink.
    let union = Union::new(vec![
        Ball::new(Vector2::new(-1.0, 0.0), 0.5).unwrap(),
        Ball::new(Vector2::new(1.0, 0.0), 0.5).unwrap(),
    ])
    .unwrap();
    assert!(union.curvature_on_ball(&Vector2::zeros(), 0.1).is_none());
    assert!(union
        .curvature_on_ball(&Vector2::new(-0.9, 1.0), 0.1)
        .is_some());
    // NaN never yields a bound.
    let ball = Ball::new(Vector2::zeros(), 0.5).unwrap();
    assert!(ball
        .curvature_on_ball(&Vector2::new(f64::NAN, 0.0), 0.1)
        .is_none());
}
