//! Evaluation of runs beyond [`Metrics`]: the nominal-vs-filtered comparison from one start, the
//! CLF residual along a run (paper, Eqs. eqn_stability and node-clf), and per-trace summaries
//! (lowest sampled h, first intervention, infeasible fraction).

use crate::{simulate, Error, MetricSettings, Metrics, RunSettings, Trace};
use ds_models::{DynamicalSystem, StabilityCertificate};
use geometry::SafetyFunction;
use nalgebra::SVector;
use safety_qp::{FilterStatus, Nominal, SafetyFilter};

impl<const N: usize> Trace<N> {
    /// min_k h(x_k) over the recorded samples (state length unit; +inf for a trace without
    /// samples). This is [`Metrics::min_safety`] of the run; [`Trace::lowest_safety`] also sees
    /// the RK4 stages between samples.
    pub fn min_safety(&self) -> f64 {
        self.samples
            .iter()
            .map(|s| s.safety)
            .fold(f64::INFINITY, f64::min)
    }

    /// The time (s) of the first sample whose correction exceeds `threshold`, ||u_k|| > eps
    /// (the intervention test of Table I); `None` when the filter never intervenes.
    pub fn first_intervention(&self, threshold: f64) -> Option<f64> {
        self.samples
            .iter()
            .find(|s| s.correction.norm() > threshold)
            .map(|s| s.time)
    }

    /// The fraction of samples whose tick was infeasible (`FilterStatus::Infeasible`, a
    /// fallback applied), in [0, 1]; 0 for a trace without samples.
    pub fn infeasible_fraction(&self) -> f64 {
        let infeasible = self
            .samples
            .iter()
            .filter(|s| matches!(s.status, FilterStatus::Infeasible { .. }))
            .count();
        infeasible as f64 / self.samples.len().max(1) as f64
    }
}

/// The largest CLF residual along a run, max_k grad V_L(x_k) . x_dot_k + alpha_L V_L(x_k), with
/// x_dot_k the command applied at sample k (1/s times the unit of V_L). A value <= 0 means the
/// certified exponential decay V_L_dot <= -alpha_L V_L (paper, Eq. eqn_stability; the constraint
/// node-clf of the last-layer projection) held at every sample; -inf for a trace without
/// samples.
pub fn lyapunov_residual<const N: usize>(
    trace: &Trace<N>,
    certificate: &StabilityCertificate<N>,
) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for s in &trace.samples {
        let (v, g) = certificate.lyapunov_and_gradient(&s.state);
        worst = worst.max(g.dot(&s.command) + certificate.decay_rate() * v);
    }
    worst
}

/// A filtered run and the nominal run from the same start with the same settings, and the
/// filtered run's metrics against the nominal (paper, Table I and Fig. "main": nominal dashed,
/// filtered solid).
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison<const N: usize> {
    /// The run of f alone (`safety_qp::Nominal`, reporting h of the compared obstacle).
    pub nominal: Trace<N>,
    /// The run under the filter.
    pub filtered: Trace<N>,
    /// [`Metrics::of`] the filtered run against the nominal.
    pub metrics: Metrics,
}

impl<const N: usize> Comparison<N> {
    /// Simulates the nominal DS `ds` and the filtered system from `start` with the same settings
    /// ([`simulate`]: RK4, the filter at every stage); the nominal run reports h of `safety`.
    /// Errors are those of [`simulate`] (settings, a non-finite start).
    pub fn run<D, F, S>(
        ds: &D,
        filter: &F,
        safety: S,
        start: SVector<f64, N>,
        run: &RunSettings,
        metrics: &MetricSettings,
    ) -> Result<Self, Error>
    where
        D: DynamicalSystem<N> + ?Sized,
        F: SafetyFilter<N> + ?Sized,
        S: SafetyFunction<N>,
    {
        let nominal = simulate(ds, &Nominal::new(ds, safety), start, run)?;
        let filtered = simulate(ds, filter, start, run)?;
        let metrics = Metrics::of(&filtered, &nominal, metrics);
        Ok(Self {
            nominal,
            filtered,
            metrics,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ds_models::LinearDs;
    use geometry::Ball;
    use nalgebra::{Matrix2, Vector2};
    use safety_qp::{CbfOnH, CbfOnHSettings};

    fn settings() -> RunSettings {
        RunSettings {
            step: 0.01,
            duration: 6.0,
            goal_tolerance: 0.05,
            stop_at_goal: false,
            stall_speed: 1e-3,
        }
    }

    const METRICS: MetricSettings = MetricSettings {
        intervention_threshold: 1e-6,
        boundary_band: 0.1,
    };

    /// Along the nominal run of x_dot = -x with V_L = ||x||^2 (alpha_L = 2 by the Lyapunov
    /// equation), grad V_L . x_dot + alpha_L V_L = -2 ||x||^2 + 2 ||x||^2 = 0 at every sample,
    /// and a command twice as fast gives -2 ||x||^2 < 0.
    #[test]
    fn lyapunov_residual_is_zero_on_the_tight_linear_decay() {
        let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
        let far = Ball::new(Vector2::new(10.0, 10.0), 0.5).unwrap();
        let trace = simulate(
            &ds,
            &Nominal::new(&ds, far),
            Vector2::new(1.0, 0.5),
            &settings(),
        )
        .unwrap();
        let c = ds.certificate();
        let residual = lyapunov_residual(&trace, c);
        let scale = c.decay_rate() * c.lyapunov_and_gradient(&Vector2::new(1.0, 0.5)).0;
        assert!(residual.abs() <= 1e-12 * scale, "{residual}");
        let mut fast = trace.clone();
        for s in &mut fast.samples {
            s.command *= 2.0;
        }
        let worst = fast
            .samples
            .iter()
            .map(|s| {
                let (v, _) = c.lyapunov_and_gradient(&s.state);
                -c.decay_rate() * v
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((lyapunov_residual(&fast, c) - worst).abs() <= 1e-12);
        assert!(lyapunov_residual(&fast, c) < 0.0);
        let empty = Trace {
            samples: vec![],
            ..trace
        };
        assert_eq!(lyapunov_residual(&empty, c), f64::NEG_INFINITY);
    }

    /// The comparison's runs are those of `simulate`, and its metrics `Metrics::of` them; the
    /// summaries agree with direct computations over the samples.
    #[test]
    fn comparison_equals_the_separate_runs() {
        let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
        let ball = Ball::new(Vector2::new(1.0, 0.0), 0.3).unwrap();
        let filter =
            CbfOnH::new(&ds, ball, CbfOnHSettings::default().with_safety_gain(4.0)).unwrap();
        // With alpha_h = 4 the row -|f . n| + 4 h >= 0 is inactive while x1 > 1.73 on the axis.
        let start = Vector2::new(3.0, 0.05);
        let c = Comparison::run(&ds, &filter, ball, start, &settings(), &METRICS).unwrap();
        let nominal = simulate(&ds, &Nominal::new(&ds, ball), start, &settings()).unwrap();
        let filtered = simulate(&ds, &filter, start, &settings()).unwrap();
        assert_eq!(c.nominal, nominal);
        assert_eq!(c.filtered, filtered);
        assert_eq!(c.metrics, Metrics::of(&filtered, &nominal, &METRICS));
        // The nominal run heads into the ball, the filtered one keeps h >= 0.
        assert!(c.nominal.min_safety() < 0.0);
        assert!(c.filtered.min_safety() >= -1e-9);
        assert_eq!(c.filtered.min_safety(), c.metrics.min_safety);
        // CBF-on-h is off far from the ball: it first corrects after t = 0, where the nominal
        // never does.
        let first = c.filtered.first_intervention(1e-6).unwrap();
        assert!(first > 0.0);
        assert!(c
            .filtered
            .samples
            .iter()
            .all(|s| s.time >= first || s.correction.norm() <= 1e-6));
        assert_eq!(c.nominal.first_intervention(1e-6), None);
        assert_eq!(c.nominal.infeasible_fraction(), 0.0);
        let f = c.filtered.infeasible_fraction();
        assert!((0.0..=1.0).contains(&f));
    }
}
