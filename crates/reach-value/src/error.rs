//! The error type of the reach-value crate.

/// Why a value function could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The queried state (or a setting) is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A setting that must be strictly positive is not.
    #[error("setting {what} must be positive, found {value}")]
    NotPositive {
        /// The setting.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A count setting lies outside its documented range.
    #[error("setting {what} = {value} is outside its range [{min}, {max}]")]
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
    /// Assumption 3 fails: the obstacle reaches into the eta-ball around the attractor.
    #[error("attractor is not clear of the obstacles: min h over the eta-ball is at most {clearance} (must be > 0)")]
    AttractorNotClear {
        /// The lower bound found for min h over the eta-ball.
        clearance: f64,
    },
    /// Assumption 3 fails for one obstacle of several ([`crate::RolloutValues`]): obstacle
    /// `obstacle` (its index) reaches into the eta-ball around the attractor.
    #[error("obstacle {obstacle} is not clear of the attractor: min h over the eta-ball is at most {clearance} (must be > 0)")]
    ObstacleNotClear {
        /// The index of the obstacle.
        obstacle: usize,
        /// The lower bound found for its min h over the eta-ball.
        clearance: f64,
    },
    /// An index names no obstacle ([`crate::RolloutValues`] has `obstacles` of them).
    #[error("no obstacle {index}: there are {obstacles}")]
    NoObstacle {
        /// The index given.
        index: usize,
        /// The number of obstacles.
        obstacles: usize,
    },
    /// A buffer or input has the wrong length.
    #[error("{what}: expected length {expected}, found {found}")]
    DimensionMismatch {
        /// The buffer or input.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// The h_eta cap assumes a static obstacle: a value function that predicts obstacle motion
    /// needs `HorizonCap::Off` (docs/math.md, "Moving obstacles").
    #[error(
        "the h_eta cap assumes a static obstacle; predicting obstacle motion needs HorizonCap::Off"
    )]
    CapNeedsStaticObstacle,
    /// The paper's horizon rule (Eq. tfin) needs the quadratic bound c2, which a learned V_L lacks.
    #[error("the paper's horizon rule needs a quadratic Lyapunov function; use the Lyapunov-level rule with a learned V_L")]
    HorizonNeedsQuadratic,
    /// The minimum search produced no candidate minimiser (an internal invariant failed; the
    /// state is not certified).
    #[error("the minimum search found no minimiser of h along the rollout (internal error: please report)")]
    NoMinimiser,
    /// The adaptive integrator could not reach the horizon.
    #[error("rollout integration failed at t = {time} s: {reason}")]
    IntegrationFailed {
        /// The time reached.
        time: f64,
        /// What went wrong.
        reason: &'static str,
    },
}
