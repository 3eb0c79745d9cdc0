//! The error type of the liveness crate.

use crate::Family;

/// Why a benchmark, a scene or a run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A shape could not be built.
    #[error("obstacle: {0}")]
    Geometry(#[from] geometry::Error),
    /// A DS could not be built.
    #[error("dynamical system: {0}")]
    Model(#[from] ds_models::Error),
    /// A value function could not be built or evaluated (e.g. V(x0) of a start).
    #[error("value function: {0}")]
    Value(#[from] reach_value::Error),
    /// A filter could not be built.
    #[error("filter: {0}")]
    Filter(#[from] safety_qp::Error),
    /// A simulation refused its settings or initial state.
    #[error("simulation: {0}")]
    Simulation(#[from] closed_loop::Error),
    /// A number that must be finite is not.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A count lies outside its documented range.
    #[error("{what} = {value} is outside its range [{min}, {max}]")]
    OutOfRange {
        /// The setting.
        what: &'static str,
        /// The value given.
        value: usize,
        /// The smallest accepted.
        min: usize,
        /// The largest accepted.
        max: usize,
    },
    /// A start box whose upper corner is not above its lower corner in both coordinates.
    #[error(
        "start box is empty: lower corner ({min_x}, {min_y}), upper corner ({max_x}, {max_y})"
    )]
    EmptyDomain {
        /// Lower corner, x.
        min_x: f64,
        /// Lower corner, y.
        min_y: f64,
        /// Upper corner, x.
        max_x: f64,
        /// Upper corner, y.
        max_y: f64,
    },
    /// A learned family was asked for without its model.
    #[error("the {family} family needs its model (the caller loads the fixture)")]
    MissingModel {
        /// The family.
        family: Family,
    },
    /// No valid scene was drawn within the redraw limit (the family's settings leave too little
    /// room for obstacles clear of the attractor and starts clear of the obstacles).
    #[error("{family} scene {index}: no valid scene in {redraws} draws (limit {limit})")]
    NoScene {
        /// The family.
        family: Family,
        /// The scene's index.
        index: usize,
        /// Draws made.
        redraws: usize,
        /// [`crate::MAX_REDRAWS`].
        limit: usize,
    },
    /// A start index beyond the scene's starts.
    #[error("start {start} of a scene with {starts} starts")]
    NoStart {
        /// The index asked for.
        start: usize,
        /// The scene's number of starts.
        starts: usize,
    },
}
