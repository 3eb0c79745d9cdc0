//! Minimum-norm safety filters for DS motion policies, and the baselines they are compared with.
//!
//! The paper's filter (Sec. "The Safety Filter", Eq. qp-safety) corrects the nominal velocity f(x)
//! by the smallest u with grad V . (f + u) + alpha_V V >= 0, V the reachability value function of
//! `reach-value`: it is inactive on every nominally safe trajectory. This crate provides
//! - the per-step core on plain data ([`Barrier`], [`Constraint`], [`project_one`],
//!   [`solve_small`], [`ClarabelQp`]);
//! - the filters, one call per control tick ([`SafetyFilter::filter`], allocation-free):
//!   [`BarrierFilter`] (the project's default: one value function per obstacle, a CBF on each V_i,
//!   a CBF on h_i only while obstacle i is in recovery from V_i < 0, the optional Lyapunov slack;
//!   docs/math.md "One filter over k obstacles", "Recovery from V < 0"),
//!   [`StackedFilter`] (CBF-on-V + CBF-on-h, Sec. "Saddle point removal", as the paper has it),
//!   [`CbfOnV`] (Eq. qp-safety alone), [`LyapunovSlackFilter`] (Eq. qp-safety1), and for the
//!   Neural ODE the paper's last-layer projection [`LastLayerFilter`] (Eqs. node-clf, node-cbf);
//! - the baselines [`CbfOnH`] (Sec. "Geometric CBF") and [`ModulationFilter`] (Sec. "Modulation").
//!
//! Every tick returns a [`FilterOutcome`] (command, correction, status, V, h), never a panic:
//! infeasible constraints give [`FilterStatus::Infeasible`] with a documented [`Fallback`].
//!
//! Invariants: pure maths (no I/O, clock or threads in this crate; Clarabel keeps its own timers);
//! gains in 1/s, velocities in state units per second.
//!
//! # Examples
//! ```
//! use ds_models::{LinearDs, DynamicalSystem};
//! use geometry::Ball;
//! use nalgebra::{Matrix2, Vector2};
//! use reach_value::{ClosedFormSettings, ClosedFormValue};
//! use safety_qp::{BarrierFilter, BarrierSettings, FilterStatus, SafetyFilter};
//!
//! let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros())?;
//! // Two obstacles, one value function each (the filter takes f and h from them).
//! let near = ClosedFormValue::new(&ds, Ball::new(Vector2::new(2.0, 0.0), 0.5)?, ClosedFormSettings::default())?;
//! let far = ClosedFormValue::new(&ds, Ball::new(Vector2::new(-2.0, 1.0), 0.4)?, ClosedFormSettings::default())?;
//! let filter = BarrierFilter::new(vec![&near, &far], BarrierSettings::default())?;
//! // Head-on towards the first ball: the nominal rollout is unsafe, so the filter corrects...
//! let tick = filter.filter(&Vector2::new(4.0, 0.0))?;
//! assert_eq!(tick.status, FilterStatus::Corrected);
//! // ...and a state whose rollout is safe for both passes through unchanged.
//! filter.reset();
//! let tick = filter.filter(&Vector2::new(0.0, 3.0))?;
//! assert_eq!(tick.status, FilterStatus::Passthrough);
//! assert_eq!(tick.command, ds.velocity(&Vector2::new(0.0, 3.0)));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod barrier;
mod clarabel_qp;
mod error;
mod filters;
mod last_layer;
mod modulation;
mod qp;

pub use barrier::{BarrierFilter, BarrierSettings, Escape, LyapunovSlack, Recovery, MAX_OBSTACLES};
pub use clarabel_qp::{ClarabelQp, MAX_CLARABEL_ROWS};
pub use error::Error;
pub use filters::{
    lyapunov_slack_rows, CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, Fallback, FilterOutcome,
    FilterStatus, InfeasiblePolicy, LyapunovSlackFilter, LyapunovSlackSettings, Nominal,
    SafetyFilter, StackedFilter, StackedSettings,
};
pub use last_layer::{LastLayerFilter, LastLayerSettings};
pub use modulation::{modulate, ModulationFilter, ModulationSettings, TailEffect};
pub use qp::{project_one, solve_small, Barrier, Constraint, QpSolution, MAX_ROWS};
