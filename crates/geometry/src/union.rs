//! Several obstacles as one safety function, and a safety margin around one.

use crate::{check_positive, Error, SafetyFunction, SafetyValue, Smoothness};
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
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        let mut best = self.members[0].evaluate(x);
        for m in &self.members[1..] {
            let s = m.evaluate(x);
            if s.value < best.value {
                best = s;
            }
        }
        best
    }

    fn value(&self, x: &SVector<f64, N>) -> f64 {
        self.members
            .iter()
            .map(|m| m.value(x))
            .fold(f64::INFINITY, f64::min)
    }

    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        self.members
            .iter()
            .map(|m| m.lower_bound_on_ball(centre, radius))
            .fold(f64::INFINITY, f64::min)
    }

    /// Smooth where one member is the minimum over the whole ball: its upper bound there
    /// (h_k(c) + G_k r) lies below every other member's lower bound. Elsewhere (where two members
    /// may cross) the hard minimum has a kink: `None`.
    fn smoothness_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Smoothness> {
        let (k, lowest) = self
            .members
            .iter()
            .map(|m| m.value(centre))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let smooth = self.members[k].smoothness_on_ball(centre, radius)?;
        let upper = lowest + smooth.gradient * radius;
        let separated = self
            .members
            .iter()
            .enumerate()
            .all(|(i, m)| i == k || m.lower_bound_on_ball(centre, radius) > upper);
        separated.then_some(smooth)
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
    /// A smooth union with `sharpness` beta > 0 (1 / length unit).
    pub fn new(members: Vec<S>, sharpness: f64) -> Result<Self, Error> {
        if members.is_empty() {
            return Err(Error::EmptyUnion);
        }
        check_positive("softmin sharpness", sharpness)?;
        Ok(Self { members, sharpness })
    }

    /// The largest gap between this smooth minimum and the hard one: ln(n) / beta.
    pub fn error_bound(&self) -> f64 {
        (self.members.len() as f64).ln() / self.sharpness
    }
}

impl<const N: usize, S: SafetyFunction<N>> SafetyFunction<N> for SmoothUnion<S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        let beta = self.sharpness;
        let min = self
            .members
            .iter()
            .map(|m| m.value(x))
            .fold(f64::INFINITY, f64::min);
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
    }

    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        self.members
            .iter()
            .map(|m| m.lower_bound_on_ball(centre, radius))
            .fold(f64::INFINITY, f64::min)
            - self.error_bound()
    }

    /// The softmin of smooth members is smooth: its gradient is a convex combination of theirs,
    /// and its Hessian sum_k w_k H_k - beta Cov_w(grad h_k) is at most max_k L_k + beta G^2.
    fn smoothness_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Smoothness> {
        let mut gradient: f64 = 0.0;
        let mut curvature: f64 = 0.0;
        for m in &self.members {
            let s = m.smoothness_on_ball(centre, radius)?;
            gradient = gradient.max(s.gradient);
            curvature = curvature.max(s.curvature);
        }
        Some(Smoothness {
            gradient,
            curvature: curvature + self.sharpness * gradient * gradient,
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
    /// `inner` grown by `margin` >= 0 (length unit of the state).
    pub fn new(inner: S, margin: f64) -> Result<Self, Error> {
        if !margin.is_finite() {
            return Err(Error::NotFinite {
                what: "safety margin",
            });
        }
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
        let s = self.inner.evaluate(x);
        SafetyValue {
            value: s.value - self.margin,
            gradient: s.gradient,
        }
    }
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        self.inner.value(x) - self.margin
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        self.inner.lower_bound_on_ball(centre, radius) - self.margin
    }
    fn smoothness_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Smoothness> {
        self.inner.smoothness_on_ball(centre, radius)
    }
}
