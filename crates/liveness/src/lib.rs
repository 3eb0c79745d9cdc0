//! A seeded liveness benchmark of the safety filters: do filtered runs reach the goal, and do
//! they stay out of the obstacles, on random scenes?
//!
//! The paper's claim (Sec. "The Safety Filter", Proposition 1) is that the filter on the
//! reachability value V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) never corrects a motion
//! whose nominal future is safe ({V >= 0}) and still brings every start to the goal without
//! collision. This crate measures it: a documented scene generator ([`Family`],
//! [`FamilySettings`], [`Scene`]) draws DS, obstacles and starts from a seed, and the runner
//! ([`Benchmark`]) runs the nominal DS and every filter ([`Method`]) from every start, with
//! `closed-loop`'s RK4 (the filter at every stage), its sampled-data loop, or its moving-obstacle
//! loop, and tallies ([`FamilyReport`], [`Tally`]) how runs end (reached, stalled, timed out,
//! failed), which met h < 0 at any RK4 stage (collided), split by the sign of V(x0) as the
//! certified value functions of `reach-value` compute it for the union of the obstacles (the
//! least of the obstacles' own values); the intervention rate and effort on the runs whose
//! nominal future is safe; and the time to goal against the nominal run. The default filter
//! ([`DEFAULT_METHOD`]) is `safety_qp::BarrierFilter`, one value function per obstacle; the
//! others are the stacked filter, CBF-on-V alone, CBF-on-h and modulation. A run the filter
//! drives beyond [`ESCAPE_RADIUS`] length units from x* is stopped and counted as failed.
//!
//! Scene families (lengths in the family's unit L: 1 m for the analytic ones, the learned start
//! box's longest side / 6 for the learned ones; [`FamilySettings::of`] holds every number):
//! - (a) spiral DS, sigma in [0.2, 1] 1/s, |omega| <= 3 rad/s; (b) non-normal linear DS,
//!   A = R [[-a, b], [0, -c]] R^T, a, c in [0.3, 1.5] 1/s, |b| in [2, 6] 1/s; both with
//!   closed-form value functions, starts uniform in [-3, 3]^2;
//! - (c) the LPV-DS and (d) the Neural ODE learned on LASA JShape, passed in by the caller
//!   ([`Models`]: the crate reads no file), with rollout value functions, starts uniform in a
//!   box around the demonstrations;
//! - moving: spiral scenes where one obstacle comes to rest on the start's nominal path, at
//!   constant velocity or by a jump ([`Motion`]);
//! - sampled: spiral scenes with the filter at 100 Hz, its command held, a 1 kHz plant.
//!
//! Each scene has one to five obstacles (balls, oriented boxes, flower stars, each with
//! probability 1/3, of outer radius 0.2 L to 0.7 L); around the attractor (analytic families:
//! at a uniform angle, the outer circle 0.15 L to 2.15 L from x*) or in the start box (learned
//! families, surface at least 0.15 L from x*). A scene whose value functions refuse an obstacle
//! (Assumption 3: the eta-ball around x* must be clear) is redrawn, and so is a start within
//! 0.02 L of an obstacle; both are counted ([`Scene::redraws`], [`Scene::start_redraws`]).
//!
//! Invariants: pure maths (no I/O, clock, environment or thread: callers spread scenes over
//! threads themselves, [`Benchmark::run`] runs them in order); deterministic for a seed: scene i
//! of a family is a function of (seed, family, i) only, drawn with our own SplitMix64
//! ([`rng::SplitMix64`]); bad settings and failed constructions are a typed [`Error`].
//!
//! # Examples
//! ```
//! use liveness::{Benchmark, Domain, Family, Method, Models};
//! use nalgebra::Vector2;
//!
//! // The analytic families need no model; the learned box is then unused.
//! let models = Models {
//!     lpvds: None,
//!     node: None,
//!     learned_domain: Domain::new(Vector2::repeat(-1.0), Vector2::repeat(1.0))?,
//! };
//! let bench = Benchmark::new(Family::Spiral, 4, 7, models)?;
//! let report = bench.run(&[Method::CbfOnH])?;
//! let on_h = report.tally(Method::CbfOnH).unwrap();
//! assert_eq!(on_h.all.runs, 4);
//! assert_eq!(on_h.safe_start.runs + on_h.unsafe_start.runs, 4);
//! assert_eq!(on_h.all.collided, 0);
//! # Ok::<(), liveness::Error>(())
//! ```

mod error;
mod obstacle;
pub mod rng;
mod run;
mod scene;
mod values;

pub use error::Error;
pub use obstacle::{BoxObstacle, Obstacle};
pub use run::{
    barrier_settings, Benchmark, Case, Counts, End, FamilyReport, Intervention, Method, RunSummary,
    StartRecord, Tally, TimeRatio, DEFAULT_METHOD, ESCAPE_RADIUS, MAX_CASES,
};
pub use scene::{
    Domain, Family, FamilySettings, Models, Motion, MotionKind, Placement, Scene, SceneDs,
    MAX_REDRAWS, MAX_RUNS_PER_FAMILY,
};
pub use values::{closed_form_settings, rollout_settings};
