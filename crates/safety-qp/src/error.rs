//! The error type of the safety-qp crate.

/// Why a filter could not be built or could not run a tick.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A state, gain or weight that must be finite is not.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A gain or weight that must be strictly positive is not.
    #[error("{what} must be positive, found {value}")]
    NotPositive {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A setting that must not be negative (a margin) is.
    #[error("{what} must not be negative, found {value}")]
    Negative {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// The value functions of one filter are not built on the same DS.
    #[error("value function {obstacle} is built on another DS than value function 0 (attractor or f differ)")]
    MismatchedDs {
        /// The index of the first value function whose DS differs.
        obstacle: usize,
    },
    /// A solver was given a number of rows it does not take.
    #[error("{context}: expected {expected}, found {found} rows")]
    RowCount {
        /// The number expected (or the largest accepted).
        expected: usize,
        /// The number given.
        found: usize,
        /// Which call and what it takes.
        context: &'static str,
    },
    /// A modulation filter was given no obstacle.
    #[error("a modulation filter needs at least one obstacle")]
    NoObstacle,
    /// The value function failed (non-finite state, failed rollout).
    #[error("value function: {0}")]
    Value(#[from] reach_value::Error),
    /// Clarabel rejected the problem set-up or a data update.
    #[error("Clarabel: {reason}")]
    Solver {
        /// Clarabel's message.
        reason: String,
    },
}
