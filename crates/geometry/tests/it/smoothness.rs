//! The bounds the minimum search relies on (docs/math.md, "Minimum search"): on random balls,
//! `lower_bound_on_ball` is below h at every sampled point, and where `smoothness_on_ball` answers,
//! ||grad h|| and the difference quotients of grad h stay within its bounds.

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

/// Checks both bounds of `h` on `balls` random balls around `region` (a box half-width), and
/// returns how many balls had a smoothness bound (so that a test can insist it is not vacuous).
fn check_bounds<const N: usize>(h: &impl SafetyFunction<N>, region: f64, seed: u64) -> usize {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut smooth_balls = 0;
    for _ in 0..400 {
        let c = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-region..region));
        let r = 10f64.powf(rng.random_range(-3.0..0.0));
        let lower = h.lower_bound_on_ball(&c, r);
        let smooth = h.smoothness_on_ball(&c, r);
        smooth_balls += usize::from(smooth.is_some());
        for _ in 0..40 {
            let (y, z) = (in_ball(&mut rng, &c, r), in_ball(&mut rng, &c, r));
            let (sy, sz) = (h.evaluate(&y), h.evaluate(&z));
            assert!(
                sy.value >= lower - 1e-12,
                "h({y:?}) = {} below the ball bound {lower}",
                sy.value
            );
            if let Some(s) = smooth {
                assert!(sy.gradient.norm() <= s.gradient * (1.0 + 1e-12) + 1e-12);
                let quotient = (sy.gradient - sz.gradient).norm() / (y - z).norm();
                assert!(
                    quotient <= s.curvature * (1.0 + 1e-9) + 1e-9,
                    "grad h quotient {quotient} above the curvature bound {}",
                    s.curvature
                );
            }
        }
    }
    smooth_balls
}

#[test]
fn balls_capsules_and_boxes_keep_their_bounds() {
    let ball = Ball::new(Vector3::new(0.2, -0.1, 0.3), 0.4).unwrap();
    assert!(check_bounds(&ball, 1.5, 1) > 300);
    let capsule = Capsule::new(Vector2::new(-0.5, 0.0), Vector2::new(0.5, 0.2), 0.3).unwrap();
    assert!(check_bounds(&capsule, 1.5, 2) > 300);
    let cuboid = Cuboid::axis_aligned(Vector3::zeros(), Vector3::new(0.3, 0.5, 0.2)).unwrap();
    assert!(check_bounds(&cuboid, 1.5, 3) > 100);
    let polygon = ConvexPolygon::new(&[
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.1),
        Vector2::new(0.6, 0.9),
        Vector2::new(-0.2, 0.5),
    ])
    .unwrap();
    assert!(check_bounds(&polygon, 2.0, 4) > 100);
    let polyhedron = ConvexPolyhedron::new(&[
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
    ])
    .unwrap();
    assert!(check_bounds(&polyhedron, 2.0, 5) > 100);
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
    assert!(check_bounds(&star, 2.5, 6) > 300);
    let balls = [
        Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap(),
        Ball::new(Vector2::new(0.6, 0.1), 0.2).unwrap(),
    ];
    let union = Union::new(balls.to_vec()).unwrap();
    assert!(check_bounds(&union, 1.5, 7) > 200);
    let smooth = SmoothUnion::new(balls.to_vec(), 20.0).unwrap();
    assert!(check_bounds(&smooth, 1.5, 8) > 200);
    let inflated = Inflated::new(balls[0], 0.1).unwrap();
    assert!(check_bounds(&inflated, 1.5, 9) > 300);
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
fn kinks_have_no_smoothness_bound() {
    let ball = Ball::new(Vector2::zeros(), 0.5).unwrap();
    // A ball around the centre, where ||x - c|| has its kink.
    assert!(ball
        .smoothness_on_ball(&Vector2::new(0.01, 0.0), 0.1)
        .is_none());
    // Two balls whose boundaries of influence cross: the hard union's kink.
    let union = Union::new(vec![
        Ball::new(Vector2::new(-1.0, 0.0), 0.5).unwrap(),
        Ball::new(Vector2::new(1.0, 0.0), 0.5).unwrap(),
    ])
    .unwrap();
    assert!(union.smoothness_on_ball(&Vector2::zeros(), 0.1).is_none());
    assert!(union
        .smoothness_on_ball(&Vector2::new(-0.9, 1.0), 0.1)
        .is_some());
    // NaN never yields a bound.
    assert!(ball
        .smoothness_on_ball(&Vector2::new(f64::NAN, 0.0), 0.1)
        .is_none());
}
