//! The experiment settings the figures share, in one place: the filter gains, the spiral, the
//! closed-loop runs and the metrics of the paper's experiments. Where a crate's `Default` is
//! documented as the paper's setting, the test below checks that the two agree.

use closed_loop::{MetricSettings, RunSettings};
use ds_models::SpiralSettings;
use nalgebra::Vector2;
use safety_qp::{InfeasiblePolicy, StackedSettings};

/// alpha_V (1/s): the barrier gain of every CBF on V in the figures and Table I.
pub const VALUE_GAIN: f64 = 1.0;

/// alpha_h (1/s): the barrier gain of the CBFs on h in the figures (Table I searches its own).
pub const SAFETY_GAIN: f64 = 1.0;

/// w: the slack weight of the Lyapunov-slack filter (LASA panel (b)).
pub const SLACK_WEIGHT: f64 = 10.0;

/// The stacked filter of the figures: alpha_V = [`VALUE_GAIN`], alpha_h = [`SAFETY_GAIN`], CBF-on-h
/// kept when the two rows are incompatible.
pub fn gains() -> StackedSettings {
    StackedSettings::default()
        .with_value_gain(VALUE_GAIN)
        .with_safety_gain(SAFETY_GAIN)
        .with_infeasible(InfeasiblePolicy::Priority)
}

/// The spiral of the analytical figures: sigma = 0.5 1/s, omega = 2 rad/s, x* = 0.
pub fn spiral_settings() -> SpiralSettings {
    SpiralSettings::default()
        .with_decay_rate(0.5)
        .with_angular_rate(2.0)
        .with_attractor(Vector2::zeros())
}

/// Step, duration and goal tolerance of the analytical closed-loop runs.
pub fn run_settings(duration: f64) -> RunSettings {
    RunSettings::default()
        .with_step(0.01)
        .with_duration(duration)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-2)
}

/// The closed-loop runs of a LASA panel: RK4 at 0.02 s for twice the demonstration's duration,
/// goal 1 mm, stall below 0.1 mm/s.
pub fn demonstration_run(dt: f64, samples: usize) -> RunSettings {
    RunSettings::default()
        .with_step(0.02)
        .with_duration(2.0 * dt * samples as f64)
        .with_goal_tolerance(1e-3)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-4)
}

/// eps of the intervention rate (m/s) and the boundary band (m) of the metrics.
pub fn metrics() -> MetricSettings {
    MetricSettings::default()
        .with_intervention_threshold(1e-6)
        .with_boundary_band(0.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crates' defaults are documented as the paper's settings: they must stay these.
    #[test]
    fn the_crates_defaults_are_the_experiments_settings() {
        assert_eq!(StackedSettings::default(), gains());
        assert_eq!(SpiralSettings::default(), spiral_settings());
        assert_eq!(MetricSettings::default(), metrics());
        assert_eq!(RunSettings::default(), run_settings(12.0));
        let slack = safety_qp::LyapunovSlackSettings::default();
        assert_eq!(
            (slack.value_gain, slack.slack_weight),
            (VALUE_GAIN, SLACK_WEIGHT)
        );
        assert_eq!(
            safety_qp::CbfOnHSettings::default().safety_gain,
            SAFETY_GAIN
        );
        assert_eq!(safety_qp::CbfOnVSettings::default().value_gain, VALUE_GAIN);
        assert_eq!(
            safety_qp::LastLayerSettings::default().value_gain,
            VALUE_GAIN
        );
    }
}
