//! Closed-loop simulation of a DS under a safety filter, and the metrics of the paper's tables.
//!
//! The filtered system x_dot = f(x) + u(x) (paper, Sec. "The Safety Filter") is integrated either
//! with classical RK4 at a fixed step, the filter evaluated at every stage ([`simulate`]), or as a
//! sampled-data loop: the filter runs at a control rate and its output is held (zero-order hold)
//! while the plant is integrated at a finer step ([`simulate_sampled`]). With moving obstacles,
//! [`simulate_moving`] moves them to each RK4 stage's time before the filter sees the state.
//! Traces record every step and the lowest h met at any RK4 stage ([`Trace::lowest_safety`]);
//! [`Metrics`] computes the numbers of Table I (intervention rate, total effort, peak correction,
//! path deviation) and of the SE(3) table (intervention lead, correction-active fraction, boundary
//! distance, RMS command jerk), plus minimum h and goal reaching. [`Comparison`] runs the nominal
//! and the filtered system from one start and compares them; [`lyapunov_residual`] checks the
//! certified decay of V_L along a run (Eq. eqn_stability). [`simulate_arm`] runs a pose skill on
//! the simulated arm: a filter on the SE(3) goal chart at the control rate, the `arm` crate's
//! 1 kHz shaper and plant (docs/math.md, "SE(3) skills on the simulated arm").
//!
//! A run never panics, hangs or exhausts memory: settings are validated up front (typed
//! [`Error`]s; a run takes at most [`MAX_STEPS`] steps) and traces grow as the run goes. A filter
//! error ends a run with [`RunOutcome::Failed`], a NaN or infinite state, velocity or h with
//! [`RunOutcome::NotFinite`], and the trace keeps everything computed before. Pure maths: time is
//! simulated, no clock is read.
//!
//! # Examples
//! ```
//! use closed_loop::{simulate, RunOutcome, RunSettings};
//! use ds_models::LinearDs;
//! use geometry::Ball;
//! use nalgebra::{Matrix2, Vector2};
//! use safety_qp::Nominal;
//!
//! let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros())?;
//! let nominal = Nominal::new(&ds, Ball::new(Vector2::new(5.0, 5.0), 0.5)?);
//! let settings = RunSettings::default().with_duration(10.0).with_stop_at_goal(true).with_stall_speed(1e-3);
//! let trace = simulate(&ds, &nominal, Vector2::new(2.0, 0.0), &settings)?;
//! // x(t) = 2 e^{-t} reaches 0.05 at t = ln 40 = 3.69 s.
//! let RunOutcome::Reached { time } = trace.outcome else { panic!() };
//! assert!((time - 40f64.ln()).abs() < 0.011);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod arm_skill;
mod evaluation;
mod metrics;
mod sim;

pub use arm_skill::{
    simulate_arm, ArmOutcome, ArmRunError, ArmRunSettings, ArmSample, ArmScene, ArmSetup, ArmTrace,
    StaticObstacle,
};
pub use evaluation::{lyapunov_residual, Comparison};

pub use metrics::{MetricSettings, Metrics};
pub use sim::{
    simulate, simulate_moving, simulate_sampled, Error, Hold, LowestSafety, RunOutcome,
    RunSettings, Sample, SampledSettings, Trace, MAX_STEPS,
};
