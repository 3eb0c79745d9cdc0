//! Several obstacles as one safety function, and a safety margin around one.

use crate::finite::{
    bound_with, check_coordinate, curvature_with, evaluate_with, min_or_nan, nan_value, value_with,
};
use crate::{Curvature, Error, SafetyFunction, SafetyValue, MAX_COORDINATE};
use nalgebra::SVector;

/// The union of obstacles with the hard minimum h(x) = min_k h_k(x): exact, Lipschitz, not
/// differentiable where two members tie (the lowest index wins there).
#[derive(Debug, Clone)]
pub struct Union<S> {
    members: Vec<S>,
}

impl<S> Union<S> {
    /// A union of at least one obstacle.
    pub fn new(members: Vec<S>) -> Result<Self, Error> {
        if members.is_empty() {
            return Err(Error::EmptyUnion);
        }
        Ok(Self { members })
    }

    /// The members.
    pub fn members(&self) -> &[S] {
        &self.members
    }
}

impl<const N: usize, S: SafetyFunction<N>> SafetyFunction<N> for Union<S> {
    /// The member with the lowest value (the lowest index on ties); NaN if any member is NaN,
    /// since the minimum is then unknown.
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let mut best = self.members[0].evaluate(x);
            for m in &self.members[1..] {
                let s = m.evaluate(x);
                if s.value.is_nan() {
                    return nan_value();
                }
                if s.value < best.value {
                    best = s;
                }
            }
            best
        })
    }

    fn value(&self, x: &SVector<f64, N>) -> f64 {
        value_with(x, |x| {
            self.members
                .iter()
                .map(|m| m.value(x))
                .fold(f64::INFINITY, min_or_nan)
        })
    }

    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        bound_with(centre, radius, || {
            self.members
                .iter()
                .map(|m| m.lower_bound_on_ball(centre, radius))
                .fold(f64::INFINITY, min_or_nan)
        })
    }

    /// Where one member is the minimum over the whole ball (its upper bound there,
    /// h_k(c) + G_k r, lies below every other member's lower bound), that member's bounds.
    /// Elsewhere two members may cross, and the hard minimum bends down without limit there:
    /// `None`; also `None` where a member is NaN.
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || {
            let mut k = 0;
            let mut lowest = f64::INFINITY;
            for (i, m) in self.members.iter().enumerate() {
                let v = m.value(centre);
                if v.is_nan() {
                    return None;
                }
                if v < lowest {
                    (k, lowest) = (i, v);
                }
            }
            let smooth = self.members[k].curvature_on_ball(centre, radius)?;
            let upper = lowest + smooth.gradient * radius;
            let separated = self
                .members
                .iter()
                .enumerate()
                .all(|(i, m)| i == k || m.lower_bound_on_ball(centre, radius) > upper);
            separated.then_some(smooth)
        })
    }
}

/// The union with a smooth minimum (softmin, as the paper's SE(3) section aggregates distances):
///
/// h(x) = -(1/beta) ln sum_k exp(-beta h_k(x)),  min_k h_k - ln(n)/beta <= h <= min_k h_k.
///
/// It is an under-approximation (never calls an unsafe point safe) and differentiable everywhere
/// the members are: grad h = sum_k w_k grad h_k with the softmax weights w_k.
#[derive(Debug, Clone)]
pub struct SmoothUnion<S> {
    members: Vec<S>,
    sharpness: f64,
}

impl<S> SmoothUnion<S> {
    /// A smooth union with `sharpness` beta (1 / length unit), finite and at least
    /// 1 / [`MAX_COORDINATE`] so that the error bound ln(n) / beta stays finite
    /// ([`Error::TooSmall`]).
    pub fn new(members: Vec<S>, sharpness: f64) -> Result<Self, Error> {
        if members.is_empty() {
            return Err(Error::EmptyUnion);
        }
        if sharpness.is_nan() || sharpness == f64::INFINITY {
            return Err(Error::NotFinite {
                what: "softmin sharpness",
            });
        }
        if sharpness <= 0.0 {
            return Err(Error::NotPositive {
                what: "softmin sharpness",
                value: sharpness,
            });
        }
        if sharpness < 1.0 / MAX_COORDINATE {
            return Err(Error::TooSmall {
                what: "softmin sharpness",
                value: sharpness,
                limit: 1.0 / MAX_COORDINATE,
            });
        }
        Ok(Self { members, sharpness })
    }

    /// The largest gap between this smooth minimum and the hard one: ln(n) / beta.
    pub fn error_bound(&self) -> f64 {
        (self.members.len() as f64).ln() / self.sharpness
    }
}

impl<const N: usize, S: SafetyFunction<N>> SafetyFunction<N> for SmoothUnion<S> {
    /// Both passes evaluate the members the same way, so that the shift is exactly the smallest
    /// exponent and the sum of weights is at least 1; NaN if any member is NaN.
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let beta = self.sharpness;
            let min = self
                .members
                .iter()
                .map(|m| m.evaluate(x).value)
                .fold(f64::INFINITY, min_or_nan);
            if !min.is_finite() {
                return nan_value();
            }
            // Log-sum-exp shifted by the minimum: every exponent is <= 0.
            let mut sum = 0.0;
            let mut gradient = SVector::<f64, N>::zeros();
            for m in &self.members {
                let s = m.evaluate(x);
                let w = (-beta * (s.value - min)).exp();
                sum += w;
                gradient += w * s.gradient;
            }
            SafetyValue {
                value: min - sum.ln() / beta,
                gradient: gradient / sum,
            }
        })
    }

    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        bound_with(centre, radius, || {
            self.members
                .iter()
                .map(|m| m.lower_bound_on_ball(centre, radius))
                .fold(f64::INFINITY, min_or_nan)
                - self.error_bound()
        })
    }

    /// The softmin's gradient is a convex combination of the members', and its Hessian
    /// sum_k w_k H_k - beta Cov_w(grad h_k) bends down by at most max_k c_k + beta G^2 (c_k the
    /// members' concavities): the sum of the two.
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || {
            let mut gradient: f64 = 0.0;
            let mut concavity: f64 = 0.0;
            for m in &self.members {
                let s = m.curvature_on_ball(centre, radius)?;
                // f64::max drops NaN: a member without a finite bound gives none.
                if !(s.gradient.is_finite() && s.concavity.is_finite()) {
                    return None;
                }
                gradient = gradient.max(s.gradient);
                concavity = concavity.max(s.concavity);
            }
            Some(Curvature {
                gradient,
                concavity: concavity + self.sharpness * gradient * gradient,
            })
        })
    }
}

/// An obstacle grown by a safety margin: h(x) = h_inner(x) - margin (for a signed distance, the
/// exact signed distance to the inflated shape outside it).
#[derive(Debug, Clone, Copy)]
pub struct Inflated<S> {
    inner: S,
    margin: f64,
}

impl<S> Inflated<S> {
    /// `inner` grown by `margin` >= 0 (length unit of the state), at most
    /// [`MAX_COORDINATE`].
    pub fn new(inner: S, margin: f64) -> Result<Self, Error> {
        check_coordinate("safety margin", margin)?;
        if margin < 0.0 {
            return Err(Error::NotPositive {
                what: "safety margin",
                value: margin,
            });
        }
        Ok(Self { inner, margin })
    }

    /// The margin.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The obstacle before inflation.
    pub fn inner(&self) -> &S {
        &self.inner
    }
}

impl<const N: usize, S: SafetyFunction<N>> SafetyFunction<N> for Inflated<S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let s = self.inner.evaluate(x);
            SafetyValue {
                value: s.value - self.margin,
                gradient: s.gradient,
            }
        })
    }
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        value_with(x, |x| self.inner.value(x) - self.margin)
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        bound_with(centre, radius, || {
            self.inner.lower_bound_on_ball(centre, radius) - self.margin
        })
    }
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || {
            self.inner.curvature_on_ball(centre, radius)
        })
    }
}
