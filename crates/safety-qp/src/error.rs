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
    /// More constraints than the exact small-QP path handles (use [`crate::ClarabelQp`]).
    #[error("the exact small QP takes at most {max} constraints, found {found}")]
    TooManyConstraints {
        /// The limit.
        max: usize,
        /// The number given.
        found: usize,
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
