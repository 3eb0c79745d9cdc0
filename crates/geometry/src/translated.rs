//! A shape moved by an offset, for obstacles that move (the paper's quasi-static use: the pose is
//! updated at every control tick and V re-evaluated, with no rebuild; docs/math.md, "Moving
//! obstacles").

use crate::finite::{
    all_finite, bound_with, check_point, curvature_with, evaluate_with, value_with,
};
use crate::{Curvature, Error, ModulationGeometry, SafetyFunction, SafetyValue};
use nalgebra::SVector;

/// The shape `S` moved by `offset`: h(x) = h_S(x - offset), grad h(x) = grad h_S(x - offset).
///
/// A signed distance stays a signed distance (a translation is an isometry), so the ball bounds
/// of the minimum search and the modulation geometry carry over with the shifted centre.
/// Moving it ([`Translated::set_offset`]) writes `N` numbers: no allocation, no rebuild of the
/// shape.
///
/// Non-finite values (docs/math.md, "Non-finite values"): NaN at a non-finite state; at a finite
/// state the shape's answer at x - offset, which is NaN where that difference overflows (a state
/// within about [`MAX_COORDINATE`](crate::MAX_COORDINATE) of `±f64::MAX`). To rounding,
/// `Translated::new(shape at c, d)` is the shape built at c + d (one more rounding, of x - d).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Translated<S, const N: usize> {
    shape: S,
    offset: SVector<f64, N>,
}

impl<S, const N: usize> Translated<S, N> {
    /// `shape` moved by `offset` (length unit of the state); the offset must be finite and
    /// within [`MAX_COORDINATE`](crate::MAX_COORDINATE) ([`Error::NotFinite`],
    /// [`Error::TooLarge`]).
    pub fn new(shape: S, offset: SVector<f64, N>) -> Result<Self, Error> {
        check_point("translation offset", &offset)?;
        Ok(Self { shape, offset })
    }

    /// The offset.
    pub fn offset(&self) -> &SVector<f64, N> {
        &self.offset
    }

    /// Moves the shape to `offset` (from where it was built, not from the current offset);
    /// checked like [`Translated::new`], and on error the offset is unchanged. Allocation-free.
    pub fn set_offset(&mut self, offset: SVector<f64, N>) -> Result<(), Error> {
        check_point("translation offset", &offset)?;
        self.offset = offset;
        Ok(())
    }

    /// The shape before the move.
    pub fn shape(&self) -> &S {
        &self.shape
    }

    /// A point of the shape's frame: x - offset.
    #[inline]
    fn local(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        x - self.offset
    }
}

impl<S: SafetyFunction<N>, const N: usize> SafetyFunction<N> for Translated<S, N> {
    #[inline]
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| self.shape.evaluate(&self.local(x)))
    }

    #[inline]
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        value_with(x, |x| self.shape.value(&self.local(x)))
    }

    /// The shape's bound over the ball moved back by the offset: the ball of `radius` around
    /// centre - offset is the image of the ball around `centre`.
    #[inline]
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        bound_with(centre, radius, || {
            self.shape.lower_bound_on_ball(&self.local(centre), radius)
        })
    }

    /// A translation changes neither the gradient's norm nor the concavity: the shape's bounds on
    /// the moved-back ball.
    #[inline]
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || {
            self.shape.curvature_on_ball(&self.local(centre), radius)
        })
    }
}

impl<S: ModulationGeometry<N>, const N: usize> ModulationGeometry<N> for Translated<S, N> {
    /// Gamma of the shape at x - offset; NaN at a non-finite state.
    fn gamma(&self, x: &SVector<f64, N>) -> f64 {
        if !all_finite(x) {
            return f64::NAN;
        }
        let g = self.shape.gamma(&self.local(x));
        if g.is_finite() {
            g
        } else {
            f64::NAN
        }
    }

    /// The shape's normal at x - offset (a translation does not turn directions).
    fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        direction(x, |y| self.shape.normal(y), &self.offset)
    }

    /// The shape's reference point, moved (finite: both terms are within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE) for the shapes of this crate).
    fn reference_point(&self) -> SVector<f64, N> {
        self.shape.reference_point() + self.offset
    }

    /// The shape's reference direction at x - offset.
    fn reference_direction(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        direction(x, |y| self.shape.reference_direction(y), &self.offset)
    }
}

/// A direction of the shape at x - offset: NaN at a non-finite state or where the shape's answer
/// is not finite (the crate's rule).
#[inline]
fn direction<const N: usize>(
    x: &SVector<f64, N>,
    f: impl FnOnce(&SVector<f64, N>) -> SVector<f64, N>,
    offset: &SVector<f64, N>,
) -> SVector<f64, N> {
    let nan = || SVector::repeat(f64::NAN);
    if !all_finite(x) {
        return nan();
    }
    let d = f(&(x - offset));
    if all_finite(&d) {
        d
    } else {
        nan()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::{Ball, Cuboid, Flower, StarShape, MAX_COORDINATE};
    use nalgebra::{Matrix2, Vector2, Vector3};
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    fn random_vector<const N: usize>(rng: &mut SmallRng, half_width: f64) -> SVector<f64, N> {
        SVector::from_fn(|_, _| rng.random_range(-half_width..half_width))
    }

    /// |a - b| within a few ulps of the coordinates involved.
    fn close(a: f64, b: f64, scale: f64) -> bool {
        (a - b).abs() <= 16.0 * f64::EPSILON * scale.max(1.0)
    }

    /// The moved shape against the shape built at the moved place, on random points: h, grad h,
    /// the ball bound and the curvature bound.
    fn agrees<const N: usize>(
        moved: &impl SafetyFunction<N>,
        built: &impl SafetyFunction<N>,
        rng: &mut SmallRng,
        scale: f64,
    ) {
        for _ in 0..500 {
            let x = random_vector::<N>(rng, 6.0);
            let (a, b) = (moved.evaluate(&x), built.evaluate(&x));
            assert!(close(a.value, b.value, scale), "{x:?}: {a:?} vs {b:?}");
            assert!(
                (a.gradient - b.gradient).norm() <= 1e-9,
                "{x:?}: {a:?} vs {b:?}"
            );
            assert_eq!(moved.value(&x).to_bits(), a.value.to_bits());
            let r = rng.random_range(0.0..2.0);
            let (la, lb) = (
                moved.lower_bound_on_ball(&x, r),
                built.lower_bound_on_ball(&x, r),
            );
            assert!(close(la, lb, scale), "{x:?} r {r}: {la} vs {lb}");
            match (
                moved.curvature_on_ball(&x, r),
                built.curvature_on_ball(&x, r),
            ) {
                (None, None) => {}
                (Some(p), Some(q)) => {
                    assert!((p.gradient - q.gradient).abs() <= 1e-9 * q.gradient.max(1.0));
                    assert!((p.concavity - q.concavity).abs() <= 1e-9 * q.concavity.max(1.0));
                }
                (p, q) => panic!("{x:?} r {r}: curvature {p:?} vs {q:?}"),
            }
        }
    }

    #[test]
    fn a_moved_ball_equals_the_ball_built_there() {
        let mut rng = SmallRng::seed_from_u64(12);
        for _ in 0..20 {
            let c = random_vector::<3>(&mut rng, 3.0);
            let d = random_vector::<3>(&mut rng, 3.0);
            let r = rng.random_range(0.1..1.5);
            let moved = Translated::new(Ball::new(c, r).unwrap(), d).unwrap();
            let built = Ball::new(c + d, r).unwrap();
            agrees(&moved, &built, &mut rng, 12.0);
            // The modulation geometry moves with it.
            for _ in 0..50 {
                let x = random_vector::<3>(&mut rng, 6.0);
                assert!(close(moved.gamma(&x), built.gamma(&x), 12.0));
                assert!((moved.normal(&x) - built.normal(&x)).norm() < 1e-12);
                assert!(
                    (moved.reference_direction(&x) - built.reference_direction(&x)).norm() < 1e-12
                );
            }
            assert_eq!(moved.reference_point(), c + d);
        }
    }

    #[test]
    fn a_moved_star_and_box_equal_the_shapes_built_there() {
        let mut rng = SmallRng::seed_from_u64(13);
        for _ in 0..20 {
            let c = random_vector::<2>(&mut rng, 3.0);
            let d = random_vector::<2>(&mut rng, 3.0);
            let profile = Flower {
                mean_radius: rng.random_range(0.5..1.0),
                amplitude: rng.random_range(-0.3..0.3),
                lobes: rng.random_range(0..7),
                orientation: rng.random_range(-3.0..3.0),
            };
            let moved = Translated::new(StarShape::flower(c, profile).unwrap(), d).unwrap();
            let built = StarShape::flower(c + d, profile).unwrap();
            agrees(&moved, &built, &mut rng, 12.0);
            for _ in 0..50 {
                let x = random_vector::<2>(&mut rng, 6.0);
                assert!(close(moved.gamma(&x), built.gamma(&x), 12.0));
                assert!((moved.normal(&x) - built.normal(&x)).norm() < 1e-9);
            }

            let angle: f64 = rng.random_range(-3.0..3.0);
            let (s, co) = angle.sin_cos();
            let rotation = Matrix2::new(co, -s, s, co);
            let half = Vector2::new(rng.random_range(0.1..1.0), rng.random_range(0.1..1.0));
            let moved = Translated::new(Cuboid::new(c, half, rotation).unwrap(), d).unwrap();
            let built = Cuboid::new(c + d, half, rotation).unwrap();
            agrees(&moved, &built, &mut rng, 12.0);
        }
    }

    /// The moved shape's bounds are bounds of the moved h: the ball bound is below h on points
    /// of the ball, and the curvature bound holds between them.
    #[test]
    fn bounds_of_a_moved_shape_are_still_bounds() {
        let mut rng = SmallRng::seed_from_u64(14);
        let star = StarShape::flower(
            Vector2::new(0.5, -0.2),
            Flower {
                mean_radius: 0.8,
                amplitude: 0.25,
                lobes: 5,
                orientation: 0.3,
            },
        )
        .unwrap();
        let mut moved = Translated::new(star, Vector2::zeros()).unwrap();
        let mut checked = 0;
        for _ in 0..200 {
            moved.set_offset(random_vector(&mut rng, 3.0)).unwrap();
            let centre = random_vector::<2>(&mut rng, 5.0);
            let radius = rng.random_range(0.0..0.8);
            let bound = moved.lower_bound_on_ball(&centre, radius);
            let curvature = moved.curvature_on_ball(&centre, radius);
            for _ in 0..40 {
                let y = centre + random_vector::<2>(&mut rng, 1.0).cap_magnitude(radius);
                let z = centre + random_vector::<2>(&mut rng, 1.0).cap_magnitude(radius);
                let (sy, hz) = (moved.evaluate(&y), moved.value(&z));
                assert!(bound <= hz + 1e-12, "{centre:?} {radius}: {bound} > {hz}");
                if let Some(c) = curvature {
                    checked += 1;
                    assert!(sy.gradient.norm() <= c.gradient + 1e-12);
                    let taylor = sy.value + sy.gradient.dot(&(z - y))
                        - 0.5 * c.concavity * (z - y).norm_squared();
                    assert!(taylor <= hz + 1e-9, "{taylor} > {hz}");
                }
            }
        }
        // Not vacuous: most balls miss the star's centre and have a curvature bound.
        assert!(checked > 2000, "{checked}");
    }

    #[test]
    fn offsets_are_checked_and_a_refused_move_keeps_the_old_one() {
        let ball = Ball::new(Vector2::new(1.0, 0.0), 0.5).unwrap();
        assert_eq!(
            Translated::new(ball, Vector2::new(f64::NAN, 0.0)),
            Err(Error::NotFinite {
                what: "translation offset"
            })
        );
        assert_eq!(
            Translated::new(ball, Vector2::new(0.0, f64::NEG_INFINITY)),
            Err(Error::NotFinite {
                what: "translation offset"
            })
        );
        assert_eq!(
            Translated::new(ball, Vector2::new(0.0, -2e300)),
            Err(Error::TooLarge {
                what: "translation offset",
                value: -2e300,
                limit: MAX_COORDINATE
            })
        );
        let mut moved = Translated::new(ball, Vector2::new(0.5, 0.5)).unwrap();
        assert!(matches!(
            moved.set_offset(Vector2::new(1e301, 0.0)),
            Err(Error::TooLarge { .. })
        ));
        assert!(matches!(
            moved.set_offset(Vector2::new(0.0, f64::NAN)),
            Err(Error::NotFinite { .. })
        ));
        assert_eq!(moved.offset(), &Vector2::new(0.5, 0.5));
        assert_eq!(moved.value(&Vector2::new(1.5, 0.5)), -0.5);
        // The limit itself is accepted.
        moved
            .set_offset(Vector2::new(MAX_COORDINATE, -MAX_COORDINATE))
            .unwrap();
    }

    #[test]
    fn non_finite_states_give_nan_and_overflow_gives_nan() {
        let ball = Ball::new(Vector3::new(1.0, 0.0, 0.0), 0.5).unwrap();
        let moved = Translated::new(ball, Vector3::new(-1e300, 0.0, 0.0)).unwrap();
        for x in [
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::new(0.0, f64::INFINITY, 0.0),
            Vector3::new(0.0, 0.0, f64::NEG_INFINITY),
        ] {
            let s = moved.evaluate(&x);
            assert!(s.value.is_nan() && s.gradient.iter().all(|g| g.is_nan()));
            assert!(moved.value(&x).is_nan());
            assert!(moved.lower_bound_on_ball(&x, 1.0).is_nan());
            assert!(moved.curvature_on_ball(&x, 1.0).is_none());
            assert!(moved.gamma(&x).is_nan());
            assert!(moved.normal(&x).iter().all(|g| g.is_nan()));
            assert!(moved.reference_direction(&x).iter().all(|g| g.is_nan()));
        }
        // x - offset overflows: h cannot be computed, NaN (never a wrong finite value).
        let far = Vector3::new(f64::MAX, 0.0, 0.0);
        assert!(moved.value(&far).is_nan());
        assert!(moved.evaluate(&far).value.is_nan());
        assert!(moved.lower_bound_on_ball(&far, 1.0).is_nan());
        assert!(moved.curvature_on_ball(&far, 1.0).is_none());
        assert!(moved.gamma(&far).is_nan());
        // A bad ball says nothing.
        let x = Vector3::zeros();
        assert!(moved.lower_bound_on_ball(&x, -1.0).is_nan());
        assert!(moved.lower_bound_on_ball(&x, f64::NAN).is_nan());
        assert!(moved.curvature_on_ball(&x, f64::INFINITY).is_none());
        // Huge but representable: x - offset is exact here, so h is too.
        let x = Vector3::new(-1e300, 3.0, 0.0);
        assert!((moved.value(&x) - (10f64.sqrt() - 0.5)).abs() < 1e-15);
    }
}
