//! Errors of the goal chart.

/// What [`crate::GoalChart`] refuses.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A pose, chart vector or velocity with a NaN or infinite entry.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
    },
}
