//! An adaptive Dormand-Prince 5(4) integrator with Hairer's 4th-order dense output, for
//! autonomous ODEs on fixed-size states; it allocates nothing.
//!
//! Written here rather than taken from a crate because none of the maintained ones fits
//! fixed-size nalgebra states without allocating per integration (measured: ode_solvers 0.6
//! allocates 13-27 times per integration, diffsol 0.19 14 times at 450 us on a 10 s spiral; this one
//! takes about 100 us with no allocation; see ARCHITECTURE.md).

use std::ops::ControlFlow;

/// A state the integrator can work on: a fixed-size vector space with a scaled error norm.
pub(crate) trait OdeState: Copy {
    /// a self.
    fn scale(&self, a: f64) -> Self;
    /// self + a x.
    fn add_scaled(&self, a: f64, x: &Self) -> Self;
    /// Number of scalar components.
    fn len() -> usize;
    /// Sum over components of (err_i / (atol + rtol max(|y0_i|, |y1_i|)))^2.
    fn scaled_sum_squares(err: &Self, y0: &Self, y1: &Self, atol: f64, rtol: f64) -> f64;
    /// Sum over components of (x_i / (atol + rtol |y_i|))^2.
    fn weighted_sum_squares(x: &Self, y: &Self, atol: f64, rtol: f64) -> f64;
}

/// Tolerances and limits of one integration.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tolerances {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
}

/// One accepted step [t0, t0 + h] with its dense output.
pub(crate) struct DenseStep<Y> {
    pub t0: f64,
    pub h: f64,
    pub y1: Y,
    r: [Y; 5],
}

impl<Y: OdeState> DenseStep<Y> {
    /// The state at t0 + theta h, theta in [0, 1] (Hairer's contd5, 4th order).
    #[inline]
    pub fn at(&self, theta: f64) -> Y {
        let t1 = 1.0 - theta;
        // r0 + theta (r1 + t1 (r2 + theta (r3 + t1 r4)))
        let inner = self.r[3].add_scaled(t1, &self.r[4]);
        let inner = self.r[2].add_scaled(theta, &inner);
        let inner = self.r[1].add_scaled(t1, &inner);
        self.r[0].add_scaled(theta, &inner)
    }

    /// The same polynomial in the monomial basis: y(theta) = sum_k c_k theta^k, k = 0..=4
    /// (expanding r0 + theta (r1 + (1 - theta) (r2 + theta (r3 + (1 - theta) r4)))).
    #[cfg(test)]
    pub fn monomial(&self) -> [Y; 5] {
        let [r0, r1, r2, r3, r4] = &self.r;
        [
            *r0,
            r1.add_scaled(1.0, r2),
            r3.add_scaled(1.0, r4).add_scaled(-1.0, r2),
            r3.add_scaled(2.0, r4).scale(-1.0),
            *r4,
        ]
    }

    /// The monomial coefficients of one part of the state (e.g. x without the sensitivity),
    /// `part` linear.
    #[inline]
    pub fn monomial_of<const M: usize>(
        &self,
        part: impl Fn(&Y) -> nalgebra::SVector<f64, M>,
    ) -> [nalgebra::SVector<f64, M>; 5] {
        let [r0, r1, r2, r3, r4] = self.r.each_ref().map(part);
        [r0, r1 + r2, r3 + r4 - r2, -(r3 + r4 * 2.0), r4]
    }
}

/// Why an integration stopped early.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Failure {
    StepLimit { time: f64 },
    StepTooSmall { time: f64 },
    NotFinite { time: f64 },
}

// Dormand-Prince 5(4) tableau (the nodes c_i are not needed: the system is autonomous).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Integrates y' = rhs(y) from y(0) = y0 to t_end > 0, calling `observe` on every accepted step
/// (in order; the last one ends exactly at t_end). Returns the state at the time reached.
pub(crate) fn integrate<Y: OdeState>(
    mut rhs: impl FnMut(&Y) -> Y,
    y0: Y,
    t_end: f64,
    tol: &Tolerances,
    mut observe: impl FnMut(&DenseStep<Y>) -> ControlFlow<()>,
) -> Result<Y, Failure> {
    let mut t = 0.0;
    let mut y = y0;
    let mut k1 = rhs(&y);
    let mut h = initial_step(&mut rhs, &y, &k1, t_end, tol);
    let mut rejected_last = false;
    for _ in 0..tol.max_steps {
        if t_end - t <= 1e-14 * t_end.max(1.0) {
            return Ok(y);
        }
        let last = t + h >= t_end;
        if last {
            h = t_end - t;
        }
        let k2 = rhs(&y.add_scaled(h * A21, &k1));
        let k3 = rhs(&y.add_scaled(h * A31, &k1).add_scaled(h * A32, &k2));
        let k4 = rhs(&y
            .add_scaled(h * A41, &k1)
            .add_scaled(h * A42, &k2)
            .add_scaled(h * A43, &k3));
        let k5 = rhs(&y
            .add_scaled(h * A51, &k1)
            .add_scaled(h * A52, &k2)
            .add_scaled(h * A53, &k3)
            .add_scaled(h * A54, &k4));
        let k6 = rhs(&y
            .add_scaled(h * A61, &k1)
            .add_scaled(h * A62, &k2)
            .add_scaled(h * A63, &k3)
            .add_scaled(h * A64, &k4)
            .add_scaled(h * A65, &k5));
        let y1 = y
            .add_scaled(h * A71, &k1)
            .add_scaled(h * A73, &k3)
            .add_scaled(h * A74, &k4)
            .add_scaled(h * A75, &k5)
            .add_scaled(h * A76, &k6);
        let k7 = rhs(&y1);
        let err = k1
            .scale(h * E1)
            .add_scaled(h * E3, &k3)
            .add_scaled(h * E4, &k4)
            .add_scaled(h * E5, &k5)
            .add_scaled(h * E6, &k6)
            .add_scaled(h * E7, &k7);
        let err =
            (Y::scaled_sum_squares(&err, &y, &y1, tol.atol, tol.rtol) / Y::len() as f64).sqrt();
        if !err.is_finite() {
            return Err(Failure::NotFinite { time: t });
        }
        if err <= 1.0 {
            // Dense output coefficients (Hairer, contd5).
            let diff = y1.add_scaled(-1.0, &y);
            let bspl = k1.scale(h).add_scaled(-1.0, &diff);
            let r3 = diff.add_scaled(-h, &k7).add_scaled(-1.0, &bspl);
            let r4 = k1
                .scale(h * D1)
                .add_scaled(h * D3, &k3)
                .add_scaled(h * D4, &k4)
                .add_scaled(h * D5, &k5)
                .add_scaled(h * D6, &k6)
                .add_scaled(h * D7, &k7);
            let step = DenseStep {
                t0: t,
                h,
                y1,
                r: [y, diff, bspl, r3, r4],
            };
            let flow = observe(&step);
            t = if last { t_end } else { t + h };
            y = y1;
            k1 = k7;
            if flow.is_break() || last {
                return Ok(y);
            }
            let factor = (0.9 * err.powf(-0.2)).clamp(0.2, 10.0);
            h *= if rejected_last {
                factor.min(1.0)
            } else {
                factor
            };
            rejected_last = false;
        } else {
            h *= (0.9 * err.powf(-0.2)).max(0.2);
            rejected_last = true;
        }
        if h <= 1e-14 * t_end.max(1.0) {
            return Err(Failure::StepTooSmall { time: t });
        }
    }
    Err(Failure::StepLimit { time: t })
}

/// Hairer's starting step heuristic (Solving ODEs I, Sec. II.4).
fn initial_step<Y: OdeState>(
    rhs: &mut impl FnMut(&Y) -> Y,
    y0: &Y,
    f0: &Y,
    t_end: f64,
    tol: &Tolerances,
) -> f64 {
    let n = Y::len() as f64;
    let d0 = (Y::weighted_sum_squares(y0, y0, tol.atol, tol.rtol) / n).sqrt();
    let d1 = (Y::weighted_sum_squares(f0, y0, tol.atol, tol.rtol) / n).sqrt();
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(t_end);
    let f1 = rhs(&y0.add_scaled(h0, f0));
    let d2 =
        (Y::weighted_sum_squares(&f1.add_scaled(-1.0, f0), y0, tol.atol, tol.rtol) / n).sqrt() / h0;
    let h1 = if d1.max(d2) <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(0.2)
    };
    (100.0 * h0).min(h1).min(t_end)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    impl OdeState for Vector2<f64> {
        fn scale(&self, a: f64) -> Self {
            self * a
        }
        fn add_scaled(&self, a: f64, x: &Self) -> Self {
            self + x * a
        }
        fn len() -> usize {
            2
        }
        fn scaled_sum_squares(err: &Self, y0: &Self, y1: &Self, atol: f64, rtol: f64) -> f64 {
            (0..2)
                .map(|i| (err[i] / (atol + rtol * y0[i].abs().max(y1[i].abs()))).powi(2))
                .sum()
        }
        fn weighted_sum_squares(x: &Self, y: &Self, atol: f64, rtol: f64) -> f64 {
            Self::scaled_sum_squares(x, y, y, atol, rtol)
        }
    }

    /// The spiral x' = A x has the exact flow e^{-s t} R(-w t) x.
    fn exact(t: f64) -> Vector2<f64> {
        let (s, w) = (0.3, 2.0);
        let (sn, c) = (w * t).sin_cos();
        (-s * t).exp() * Matrix2::new(c, sn, -sn, c) * Vector2::new(1.0, 0.5)
    }

    #[test]
    fn steps_and_dense_output_match_the_exact_flow() {
        let a = Matrix2::new(-0.3, 2.0, -2.0, -0.3);
        for rtol in [1e-6, 1e-9, 1e-12] {
            let tol = Tolerances {
                rtol,
                atol: rtol * 1e-2,
                max_steps: 100_000,
            };
            let mut worst_node: f64 = 0.0;
            let mut worst_dense: f64 = 0.0;
            let mut worst_monomial: f64 = 0.0;
            let mut steps = 0;
            let end = integrate(
                |y| a * y,
                Vector2::new(1.0, 0.5),
                10.0,
                &tol,
                |s| {
                    steps += 1;
                    worst_node = worst_node.max((s.y1 - exact(s.t0 + s.h)).norm());
                    let c = s.monomial();
                    for th in [0.25, 0.5, 0.75] {
                        worst_dense = worst_dense.max((s.at(th) - exact(s.t0 + th * s.h)).norm());
                        let poly: Vector2<f64> = (0..5).map(|k| c[k] * th.powi(k as i32)).sum();
                        worst_monomial = worst_monomial.max((poly - s.at(th)).norm());
                    }
                    ControlFlow::Continue(())
                },
            )
            .unwrap();
            assert!((end - exact(10.0)).norm() < 100.0 * rtol, "rtol {rtol}");
            assert!(worst_node < 100.0 * rtol, "rtol {rtol}: node {worst_node}");
            assert!(
                worst_dense < 100.0 * rtol,
                "rtol {rtol}: dense {worst_dense}"
            );
            assert!(steps > 3);
            assert!(
                worst_monomial < 1e-13,
                "rtol {rtol}: monomial {worst_monomial}"
            );
        }
    }

    #[test]
    fn step_limit_is_reported() {
        let tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-14,
            max_steps: 3,
        };
        let r = integrate(
            |y: &Vector2<f64>| -y,
            Vector2::new(1.0, 0.0),
            10.0,
            &tol,
            |_| ControlFlow::Continue(()),
        );
        assert!(matches!(r, Err(Failure::StepLimit { .. })));
    }
}
