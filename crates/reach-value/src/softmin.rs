//! The softmin aggregation of the paper's SE(3) section: a smooth under-approximation of the
//! rollout minimum over sampled times.

use crate::{
    check_horizon, check_limit, check_state, check_tolerance, validate_common, BoundHorizon, Error,
    Horizon, HorizonCap, Minimiser, MinimiserKind, ValueFunction, ValueSample,
};
use ds_models::{all_finite, Flow};
use geometry::SafetyFunction;
use nalgebra::SVector;
use std::ops::ControlFlow;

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
/// Returns `None` for an empty input, mismatched lengths, a sharpness that is not positive and
/// finite, or a value that is NaN or -infinity, or when every value is +infinity (docs/math.md,
/// "Non-finite values": no NaN result is ever returned).
pub fn softmin(values: &[f64], sharpness: f64, weights: &mut [f64]) -> Option<Softmin> {
    if values.is_empty()
        || weights.len() != values.len()
        || !(sharpness.is_finite() && sharpness > 0.0)
        || values.iter().any(|v| v.is_nan() || *v == f64::NEG_INFINITY)
    {
        return None;
    }
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    if !min.is_finite() {
        return None;
    }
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

/// What [`SoftminValue::bracket`] knows of the continuous rollout minimum
/// m = min over tau in [0, T(x)] of h(phi_tau(x)) (docs/math.md, "Softmin sampling gap").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftminBracket {
    /// The paper's softmin over the samples, -(1/beta) ln sum_k exp(-beta d_k): in
    /// [sampled - ln(n)/beta, sampled], but not a bound of m.
    pub softmin: f64,
    /// min_k d_k over the samples (an upper bound of m: it is attained).
    pub sampled: f64,
    /// The sampling gap: the largest d_k - l_k, with l_k the safety function's lower bound of h
    /// over a ball that holds the path between samples k and k + 1 (its radius: the speed bound
    /// of the flow there times the sample spacing).
    pub gap: f64,
    /// A guaranteed lower bound of m: min_k l_k (and the last sample's h).
    pub lower_bound: f64,
}

/// Settings of [`SoftminValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct SoftminSettings {
    /// The horizon T(x); the samples are tau_k = k T(x) / (n - 1).
    pub horizon: Horizon,
    /// n: number of rollout samples, 2 to [`MAX_SOFTMIN_SAMPLES`].
    pub samples: usize,
    /// beta > 0: sharpness (1 / length unit); the gap to the sampled minimum is at most ln(n)/beta.
    pub sharpness: f64,
}

impl Default for SoftminSettings {
    /// [`Horizon::default`], n = 200 samples, beta = 40 per length unit (ln(n)/beta = 0.13 length
    /// units at most between the softmin term and the sampled minimum; raise beta for a tighter
    /// bound).
    fn default() -> Self {
        Self {
            horizon: Horizon::default(),
            samples: 200,
            sharpness: 40.0,
        }
    }
}

impl SoftminSettings {
    /// These settings with [`SoftminSettings::horizon`] set to `horizon`.
    pub fn with_horizon(mut self, horizon: Horizon) -> Self {
        self.horizon = horizon;
        self
    }
    /// These settings with [`SoftminSettings::samples`] set to `samples`.
    pub fn with_samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }
    /// These settings with [`SoftminSettings::sharpness`] set to `sharpness`.
    pub fn with_sharpness(mut self, sharpness: f64) -> Self {
        self.sharpness = sharpness;
        self
    }
}

/// The softmin value of the paper's Sec. "SE(3) Reachability", made sound (docs/math.md, "Softmin
/// sampling gap"): with d_k = h(phi_tau_k(x)) at n samples tau_k = k T(x) / (n - 1) of the
/// closed-form rollout,
///
/// V(x) = -(1/beta) ln sum_k exp(-beta d_k) - gap(x),
///
/// where gap(x) = max_k (d_k - l_k) is the sampling gap of [`SoftminBracket`]. The paper's softmin
/// alone lies below the *sampled* minimum, which is not a bound of the continuous one: a small
/// obstacle between two samples would read as safe. With the gap, V is at most the continuous
/// rollout minimum, so V >= 0 certifies the rollout; it is below that minimum by at most
/// ln(n)/beta plus twice the gap. The gradient is exact for the softmin term, including the
/// dependence of the sample times on T(x): sum_k w_k (S_k^T g_k + (g_k . f_k) (k/(n-1)) grad T);
/// the gap, a maximum over samples that shrinks with the spacing, is not differentiated.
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
        check_limit("samples", settings.samples, 2, MAX_SOFTMIN_SAMPLES)?;
        check_tolerance("sharpness", settings.sharpness)?;
        let (bound, _) = validate_common(&ds, &safety, &settings.horizon, HorizonCap::Off)?;
        Ok(Self {
            ds,
            safety,
            settings,
            bound,
        })
    }

    /// ln(n) / beta: the largest gap between the softmin term and the sampled minimum.
    pub fn error_bound(&self) -> f64 {
        (self.settings.samples as f64).ln() / self.settings.sharpness
    }
}

/// The most rollout samples of [`SoftminValue`] (`samples`).
pub const MAX_SOFTMIN_SAMPLES: usize = 1 << 20;

impl<D, S> SoftminValue<D, S> {
    /// The softmin term, the sampled minimum, the sampling gap and the guaranteed lower bound of
    /// the continuous rollout minimum at x (see [`SoftminBracket`]).
    pub fn bracket<const N: usize>(&self, x: &SVector<f64, N>) -> Result<SoftminBracket, Error>
    where
        D: Flow<N>,
        S: SafetyFunction<N>,
    {
        Ok(self.compute(x, false)?.0)
    }

    /// The bracket, and with `gradient` the softmin term's gradient and the sampled minimiser.
    fn compute<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        gradient: bool,
    ) -> Result<(SoftminBracket, ValueSample<N>), Error>
    where
        D: Flow<N>,
        S: SafetyFunction<N>,
    {
        check_state(x)?;
        let (ds, safety) = (&self.ds, &self.safety);
        let n = self.settings.samples;
        let beta = self.settings.sharpness;
        let horizon = self.bound.time(ds.certificate(), x);
        check_horizon(&horizon)?;
        let dt = horizon.time / (n - 1) as f64;
        // One pass over the rollout (the flow's rollout API: psi(x), and J_psi(x) for the
        // gradient, once per evaluation for the LieFlow DS): the minimum, the gap and the lower
        // bound, and the log-sum-exp with its gradient shifted by the minimum so far (when a
        // lower sample arrives, the sums are rescaled by e^{-beta (old - new)} <= 1, so no
        // exponent is positive).
        let origin = ds.rollout_origin(x, gradient);
        let mut sampled = f64::INFINITY;
        let mut argmin = 0;
        let mut gap: f64 = 0.0;
        let mut lower_bound = f64::INFINITY;
        let mut finite = true;
        let mut sum = 0.0;
        let mut grad = SVector::<f64, N>::zeros();
        ds.sample_rollout(&origin, dt, n, &mut |k, point| {
            let y = &point.state;
            let s = if gradient {
                safety.evaluate(y)
            } else {
                geometry::SafetyValue {
                    value: safety.value(y),
                    gradient: SVector::zeros(),
                }
            };
            let d = s.value;
            let l = if k + 1 < n {
                safety.lower_bound_on_ball(y, ds.rollout_window(&origin, point, dt).radius)
            } else {
                d
            };
            if !(d.is_finite() && l.is_finite()) {
                finite = false;
                return ControlFlow::Break(());
            }
            if d < sampled {
                if sampled.is_finite() {
                    let rescale = (-beta * (sampled - d)).exp();
                    sum *= rescale;
                    grad *= rescale;
                }
                sampled = d;
                argmin = k;
            }
            gap = gap.max(d - l);
            lower_bound = lower_bound.min(l);
            let w = (-beta * (d - sampled)).exp();
            sum += w;
            if gradient {
                let along = s.gradient.dot(&point.velocity) * (k as f64 / (n - 1) as f64);
                let sensitivity = ds.rollout_sensitivity(&origin, point);
                grad += w * (sensitivity.transpose() * s.gradient + along * horizon.gradient);
            }
            ControlFlow::Continue(())
        });
        if !finite {
            return Err(Error::NotFinite {
                what: "safety function h or its ball bound along the rollout",
            });
        }
        let softmin = sampled - sum.ln() / beta;
        let grad = grad / sum;
        if !(softmin.is_finite() && all_finite(&grad)) {
            return Err(Error::NotFinite {
                what: "softmin value or gradient",
            });
        }
        let kind = match argmin {
            0 => MinimiserKind::Start,
            k if k == n - 1 => MinimiserKind::HorizonEnd,
            _ => MinimiserKind::Interior,
        };
        let bracket = SoftminBracket {
            softmin,
            sampled,
            gap,
            lower_bound,
        };
        let sample = ValueSample {
            value: softmin - gap,
            gradient: grad,
            minimiser: Minimiser {
                time: argmin as f64 * dt,
                kind,
                tie: false,
                head_on: false,
            },
            horizon: horizon.time,
        };
        Ok((bracket, sample))
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> ValueFunction<N> for SoftminValue<D, S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        Ok(self.compute(x, true)?.1)
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> crate::ValueInputs<N>
    for SoftminValue<D, S>
{
    type Ds = D;
    type Safety = S;
    fn ds(&self) -> &D {
        &self.ds
    }
    fn safety(&self) -> &S {
        &self.safety
    }
}
