//! Minimum-norm safety filters for DS motion policies, and the baselines they are compared with.
//!
//! The paper's filter (Sec. "The Safety Filter", Eq. qp-safety) corrects the nominal velocity f(x)
//! by the smallest u with grad V . (f + u) + alpha_V V >= 0, V the reachability value function of
//! `reach-value`: it is inactive on every nominally safe trajectory. This crate provides
//! - the per-step core on plain data ([`Barrier`], [`Constraint`], [`project_one`],
//!   [`solve_small`], [`ClarabelQp`]);
//! - the filters, one call per control tick ([`SafetyFilter::filter`], allocation-free):
//!   [`StackedFilter`] (CBF-on-V + CBF-on-h, Sec. "Saddle point removal"; the project's default),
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
//! use safety_qp::{FilterStatus, SafetyFilter, StackedFilter, StackedSettings, InfeasiblePolicy};
//!
//! let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros())?;
//! let ball = Ball::new(Vector2::new(2.0, 0.0), 0.5)?;
//! let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default())?;
//! let settings = StackedSettings { value_gain: 1.0, safety_gain: 1.0, infeasible: InfeasiblePolicy::Priority };
//! let filter = StackedFilter::new(&ds, &value, ball, settings)?;
//! // Head-on towards the ball: the nominal rollout is unsafe, so the filter corrects...
//! let tick = filter.filter(&Vector2::new(4.0, 0.0))?;
//! assert_eq!(tick.status, FilterStatus::Corrected);
//! // ...and a state whose rollout is safe passes through unchanged.
//! let tick = filter.filter(&Vector2::new(0.0, 3.0))?;
//! assert_eq!(tick.status, FilterStatus::Passthrough);
//! assert_eq!(tick.command, ds.velocity(&Vector2::new(0.0, 3.0)));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod clarabel_qp;
mod error;
mod filters;
mod last_layer;
mod modulation;
mod qp;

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
