//! The metrics of the paper's Table I and SE(3) table, computed from traces.

use crate::Trace;

/// Thresholds of the metrics.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct MetricSettings {
    /// eps: a step intervenes when ||u|| > eps (state units / s).
    pub intervention_threshold: f64,
    /// Width of the band {0 <= h < band} around the obstacle surface for the boundary distance
    /// (state length unit).
    pub boundary_band: f64,
}

impl Default for MetricSettings {
    /// The paper's tables: eps = 1e-6 state units / s, a boundary band of 0.1 length units.
    fn default() -> Self {
        Self {
            intervention_threshold: 1e-6,
            boundary_band: 0.1,
        }
    }
}

impl MetricSettings {
    /// These settings with [`MetricSettings::intervention_threshold`] set to `intervention_threshold`.
    pub fn with_intervention_threshold(mut self, intervention_threshold: f64) -> Self {
        self.intervention_threshold = intervention_threshold;
        self
    }
    /// These settings with [`MetricSettings::boundary_band`] set to `boundary_band`.
    pub fn with_boundary_band(mut self, boundary_band: f64) -> Self {
        self.boundary_band = boundary_band;
        self
    }
}

/// The metrics of one filtered run against its nominal run (same start, same step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// Intervention rate (Table I): #{k : ||u_k|| > eps} / N over the N recorded steps.
    pub intervention_rate: f64,
    /// Total effort (Table I): sum_k ||u_k|| dt_k, the rectangle rule for the integral of ||u||.
    pub total_effort: f64,
    /// Peak correction (Table I): max_k ||u_k||.
    pub peak_correction: f64,
    /// Path deviation (Table I): sum_k ||x_k - x_nom_k|| dt_k with the nominal run sampled at the
    /// same times (held at its last state if it ended earlier).
    pub path_deviation: f64,
    /// min_k h(x_k).
    pub min_safety: f64,
    /// First time within the goal tolerance, if reached.
    pub goal_time: Option<f64>,
    /// Intervention lead (SE(3) table): time of closest approach (argmin h) minus the time of the
    /// first intervening step; `None` when the filter never intervenes.
    pub intervention_lead: Option<f64>,
    /// Correction-active fraction (SE(3) table): the simulated time with ||u|| > eps divided by
    /// the run's duration.
    pub active_fraction: f64,
    /// Boundary distance (SE(3) table): arc length travelled on steps that start within the band
    /// {h < boundary_band} of the obstacle surface.
    pub boundary_distance: f64,
    /// RMS command jerk (SE(3) table): the root mean square of the second difference of the
    /// commanded velocity divided by dt^2 over the interior samples (state units / s^3).
    pub jerk_rms: f64,
}

impl Metrics {
    /// The metrics of `run` against `nominal`.
    pub fn of<const N: usize>(
        run: &Trace<N>,
        nominal: &Trace<N>,
        settings: &MetricSettings,
    ) -> Self {
        let s = &run.samples;
        let n = s.len();
        let dt = |k: usize| {
            if k + 1 < n {
                s[k + 1].time - s[k].time
            } else if n >= 2 {
                s[n - 1].time - s[n - 2].time
            } else {
                0.0
            }
        };
        let eps = settings.intervention_threshold;
        let mut intervening = 0;
        let (mut effort, mut peak, mut deviation, mut active, mut boundary) =
            (0.0, 0.0f64, 0.0, 0.0, 0.0);
        let mut first_correction = None;
        let mut min_safety = f64::INFINITY;
        let mut closest_time = 0.0;
        for k in 0..n {
            let u = s[k].correction.norm();
            let d = dt(k);
            if u > eps {
                intervening += 1;
                active += d;
                first_correction.get_or_insert(s[k].time);
            }
            effort += u * d;
            peak = peak.max(u);
            let reference = nominal
                .samples
                .get(k)
                .or(nominal.samples.last())
                .map_or(s[k].state, |r| r.state);
            deviation += (s[k].state - reference).norm() * d;
            if s[k].safety < min_safety {
                min_safety = s[k].safety;
                closest_time = s[k].time;
            }
            if k + 1 < n && s[k].safety < settings.boundary_band {
                boundary += (s[k + 1].state - s[k].state).norm();
            }
        }
        let mut jerk2 = 0.0;
        let mut jerk_count = 0;
        for k in 1..n.saturating_sub(1) {
            let h = dt(k);
            if h > 0.0 {
                let j = (s[k + 1].command - 2.0 * s[k].command + s[k - 1].command) / (h * h);
                jerk2 += j.norm_squared();
                jerk_count += 1;
            }
        }
        let duration = if n >= 2 {
            s[n - 1].time - s[0].time + dt(n - 1)
        } else {
            0.0
        };
        Metrics {
            intervention_rate: if n > 0 {
                intervening as f64 / n as f64
            } else {
                0.0
            },
            total_effort: effort,
            peak_correction: peak,
            path_deviation: deviation,
            min_safety,
            goal_time: match run.outcome {
                crate::RunOutcome::Reached { time } => Some(time),
                _ => None,
            },
            intervention_lead: first_correction.map(|t| closest_time - t),
            active_fraction: if duration > 0.0 {
                active / duration
            } else {
                0.0
            },
            boundary_distance: boundary,
            jerk_rms: if jerk_count > 0 {
                (jerk2 / jerk_count as f64).sqrt()
            } else {
                0.0
            },
        }
    }
}
