//! The error type of the ds-learn crate.

/// Why learning failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Too few samples for the requested model.
    #[error("{what} needs at least {needed} samples, found {found}")]
    TooFewSamples {
        /// What was being fitted.
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// The number given.
        found: usize,
    },
    /// A sample or setting is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A setting is out of range.
    #[error("setting {what} is invalid: {reason}")]
    InvalidSetting {
        /// The setting.
        what: &'static str,
        /// Why.
        reason: &'static str,
    },
    /// The convex solver did not find a solution.
    #[error("{step}: the solver stopped with {status}")]
    Solver {
        /// Which optimisation.
        step: &'static str,
        /// Clarabel's status.
        status: String,
    },
    /// The matrices have no common quadratic Lyapunov function.
    #[error("no common Lyapunov matrix P exists for these A_k (best margin {margin})")]
    NoCommonLyapunov {
        /// The best decay margin found (<= 0).
        margin: f64,
    },
    /// The learned model (LPV-DS certificate, network shapes) failed its check; it is never returned.
    #[error("the learned model failed its check: {0}")]
    Uncertified(ds_models::Error),
    /// A model file could not be read.
    #[error("model JSON: {0}")]
    Json(String),
    /// The dimension is not supported by this learner.
    #[error("the LPV-DS learner supports 2-D states (the stability LMIs are second-order cones there), found {found}-D")]
    UnsupportedDimension {
        /// The dimension given.
        found: usize,
    },
}
