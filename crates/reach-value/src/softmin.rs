//! The softmin aggregation of the paper's SE(3) section: a smooth under-approximation of the
//! rollout minimum over sampled times.

use crate::{
    check_state, check_tolerance, validate_common, BoundHorizon, Error, Horizon, HorizonCap,
    Minimiser, MinimiserKind, ValueFunction, ValueSample,
};
use ds_models::Flow;
use geometry::SafetyFunction;
use nalgebra::SVector;

/// A softmin of n values with its bracket.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Softmin {
    /// -(1/beta) ln sum_k exp(-beta d_k).
    pub value: f64,
    /// min_k d_k.
    pub min: f64,
    /// ln(n) / beta: value lies in [min - bound, min].
    pub bound: f64,
}

/// The softmin of `values` with sharpness beta (SE(3) section, Eq. of V(z0)), computed with the
/// log-sum-exp shift so no exponent is positive; `weights` (same length) receives the softmax
/// weights w_k = exp(-beta d_k) / sum_j exp(-beta d_j), which are d value / d d_k.
///
/// Returns `None` for an empty input, mismatched lengths or a sharpness that is not positive.
pub fn softmin(values: &[f64], sharpness: f64, weights: &mut [f64]) -> Option<Softmin> {
    if values.is_empty() || weights.len() != values.len() || sharpness.is_nan() || sharpness <= 0.0
    {
        return None;
    }
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let mut sum = 0.0;
    for (w, &d) in weights.iter_mut().zip(values) {
        *w = (-sharpness * (d - min)).exp();
        sum += *w;
    }
    for w in weights.iter_mut() {
        *w /= sum;
    }
    Some(Softmin {
        value: min - sum.ln() / sharpness,
        min,
        bound: (values.len() as f64).ln() / sharpness,
    })
}

/// Settings of [`SoftminValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftminSettings {
    /// The horizon T(x); the samples are tau_k = k T(x) / (n - 1).
    pub horizon: Horizon,
    /// n >= 2: number of rollout samples.
    pub samples: usize,
    /// beta > 0: sharpness (1 / length unit); the gap to the sampled minimum is at most ln(n)/beta.
    pub sharpness: f64,
}

/// V(x) = -(1/beta) ln sum_k exp(-beta h(phi_tau_k(x))) over n samples of the closed-form rollout
/// (paper, Sec. "SE(3) Reachability"): differentiable everywhere, below the sampled minimum by at
/// most ln(n)/beta. The gradient is exact for this discrete formula, including the dependence of
/// the sample times on T(x): grad V = sum_k w_k (S_k^T g_k + (g_k . f_k) (k/(n-1)) grad T).
#[derive(Clone, Debug)]
pub struct SoftminValue<D, S> {
    ds: D,
    safety: S,
    settings: SoftminSettings,
    bound: BoundHorizon,
}

impl<D, S> SoftminValue<D, S> {
    /// The softmin value function; checks the settings and Assumption 3.
    pub fn new<const N: usize>(ds: D, safety: S, settings: SoftminSettings) -> Result<Self, Error>
    where
        D: Flow<N>,
        S: SafetyFunction<N>,
    {
        if settings.samples < 2 {
            return Err(Error::NotPositive {
                what: "samples - 1",
                value: settings.samples as f64 - 1.0,
            });
        }
        check_tolerance("sharpness", settings.sharpness)?;
        let (bound, _) = validate_common(&ds, &safety, &settings.horizon, HorizonCap::Off)?;
        Ok(Self {
            ds,
            safety,
            settings,
            bound,
        })
    }

    /// ln(n) / beta: the largest gap between V and the sampled minimum.
    pub fn error_bound(&self) -> f64 {
        (self.settings.samples as f64).ln() / self.settings.sharpness
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> ValueFunction<N> for SoftminValue<D, S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        check_state(x)?;
        let (ds, safety) = (&self.ds, &self.safety);
        let n = self.settings.samples;
        let beta = self.settings.sharpness;
        let horizon = self.bound.time(ds.certificate(), x);
        let dt = horizon.time / (n - 1) as f64;
        // Pass 1: the minimum, for the log-sum-exp shift. Pass 2: weights and gradient.
        let mut min = f64::INFINITY;
        let mut argmin = 0;
        ds.sample_flow(x, dt, n, &mut |k, y| {
            let d = safety.value(y);
            if d < min {
                min = d;
                argmin = k;
            }
        });
        let mut sum = 0.0;
        let mut gradient = SVector::<f64, N>::zeros();
        ds.sample_flow(x, dt, n, &mut |k, y| {
            let s = safety.evaluate(y);
            let w = (-beta * (s.value - min)).exp();
            sum += w;
            let tau = k as f64 * dt;
            let along = s.gradient.dot(&ds.velocity(y)) * (k as f64 / (n - 1) as f64);
            gradient +=
                w * (ds.sensitivity(x, tau).transpose() * s.gradient + along * horizon.gradient);
        });
        let kind = match argmin {
            0 => MinimiserKind::Start,
            k if k == n - 1 => MinimiserKind::HorizonEnd,
            _ => MinimiserKind::Interior,
        };
        Ok(ValueSample {
            value: min - sum.ln() / beta,
            gradient: gradient / sum,
            minimiser: Minimiser {
                time: argmin as f64 * dt,
                kind,
                tie: false,
                head_on: false,
            },
            horizon: horizon.time,
        })
    }
}
