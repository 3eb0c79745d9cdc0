//! The error type of the ds-learn crate, and the range checks that the settings share.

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
    /// A convex step's result, checked after the solve (the solver's status is not trusted), is
    /// not strictly positive definite where it must be: P, or M_k = -(A_k^T P + P A_k). Its
    /// smallest eigenvalue must exceed a bound on the rounding of the computed eigenvalues
    /// (`floor`, 64 N eps ||M||_F, or more where M was formed from A_k and P), so that a positive
    /// result is positive in exact arithmetic too.
    #[error("{step}: {what} {index} is not strictly positive definite after the solve (smallest eigenvalue {min_eigenvalue:e}, must exceed {floor:e})")]
    NotDefinite {
        /// "P-step", "A-step" or "common Lyapunov".
        step: &'static str,
        /// "P", "the given P" (an input of the A-step) or "-(A_k^T P + P A_k) of component".
        what: &'static str,
        /// The component k (0 for P).
        index: usize,
        /// The smallest computed eigenvalue.
        min_eigenvalue: f64,
        /// The rounding floor it must exceed.
        floor: f64,
    },
    /// The state dimension is not supported: LPV-DS learning takes 1 to
    /// [`crate::MAX_DIMENSION`] dimensions, and 3 or more only with the `sdp` feature (the
    /// stability LMIs are semidefinite constraints there; 2-D ones are second-order cones).
    #[error("{found}-D LPV-DS learning is not supported: 1 to 6 dimensions, 3 or more only with ds-learn's `sdp` feature (Clarabel's PSD cones on the system OpenBLAS)")]
    UnsupportedDimension {
        /// The dimension given.
        found: usize,
    },
    /// A real-valued setting is outside its documented range.
    #[error("setting {what} = {value} is out of range: it must be {expected}")]
    OutOfRange {
        /// The setting.
        what: &'static str,
        /// The value given.
        value: f64,
        /// The documented range, in words.
        expected: &'static str,
    },
    /// A count setting is outside its documented range.
    #[error("setting {what} = {value} is out of range: it must be {}", count_range(.min, .max))]
    CountOutOfRange {
        /// The setting.
        what: &'static str,
        /// The value given.
        value: usize,
        /// The smallest allowed.
        min: usize,
        /// The largest allowed (a documented maximum).
        max: usize,
    },
    /// Two inputs that must have matching sizes do not.
    #[error("{what}: expected {expected}, found {found}")]
    SizeMismatch {
        /// Which input.
        what: &'static str,
        /// The size required.
        expected: usize,
        /// The size given.
        found: usize,
    },
    /// A demonstration's positions and velocities differ in length.
    #[error("demonstration {demonstration} has {positions} positions but {velocities} velocities")]
    LengthMismatch {
        /// Index of the demonstration.
        demonstration: usize,
        /// Its number of positions.
        positions: usize,
        /// Its number of velocities.
        velocities: usize,
    },
    /// A demonstration has fewer samples than the computation needs.
    #[error("demonstration {demonstration} has {samples} samples, at least {needed} are needed")]
    DemonstrationTooShort {
        /// Index of the demonstration.
        demonstration: usize,
        /// Its number of samples.
        samples: usize,
        /// The minimum.
        needed: usize,
    },
    /// A demonstration sample is NaN or infinite.
    #[error(
        "demonstration {demonstration}, sample {sample}: the {quantity} {value:?} is not finite"
    )]
    NonFiniteSample {
        /// Index of the demonstration.
        demonstration: usize,
        /// Index of the sample in it.
        sample: usize,
        /// "position" or "velocity".
        quantity: &'static str,
        /// The sample's value (N entries).
        value: Vec<f64>,
    },
    /// An element of a data set (not a demonstration) is NaN or infinite.
    #[error("{what} {index} is not finite")]
    NonFiniteData {
        /// Which data.
        what: &'static str,
        /// Index of the element.
        index: usize,
    },
    /// A demonstration is inconsistent with convergence to the attractor (the criterion is on
    /// [`crate::LpvSettings::convergence_tolerance`]).
    #[error("demonstration {demonstration} ends {end_distance} from the attractor, more than {tolerance} times its largest distance to it ({largest_distance}): it does not converge there (wrong attractor, or a demonstration that moves away from it?)")]
    NotConvergent {
        /// Index of the demonstration.
        demonstration: usize,
        /// Distance of its last position to the attractor (m).
        end_distance: f64,
        /// Its largest distance to the attractor (m).
        largest_distance: f64,
        /// The tolerance applied (fraction of `largest_distance`).
        tolerance: f64,
    },
    /// The trained value network is NaN or infinite at one of its own training samples: the loss
    /// was finite in the normalised units of training, but the weights or the output scale
    /// overflow in state units.
    #[error("the trained {what} is not finite at training sample {index}")]
    TrainedNotFinite {
        /// The network ("value network").
        what: &'static str,
        /// The index of the state, in the order the trainer was given them.
        index: usize,
    },
    /// The trained value network may overflow somewhere: its weights' bound on |V| or on
    /// ||grad V|| (`bound`, in state units) reaches f64::MAX / 2, so a state exists, or may exist,
    /// where V or grad V is not finite, although the loss was finite where it was trained.
    #[error("the trained {what} can overflow: its weights bound {quantity} by {bound:e}, past f64::MAX / 2")]
    TrainedUnbounded {
        /// The network ("value network").
        what: &'static str,
        /// "|V|" or "||grad V||".
        quantity: &'static str,
        /// The bound (+infinity where it overflowed, NaN where a weight is NaN).
        bound: f64,
    },
    /// The model's velocity is NaN or infinite where it is evaluated.
    #[error("the model's velocity is not finite at {state:?} ({during} of demonstration {demonstration})")]
    ModelNotFinite {
        /// Index of the demonstration.
        demonstration: usize,
        /// The state (N entries).
        state: Vec<f64>,
        /// Where: "a sample", "the reproduction" or "a training sample".
        during: &'static str,
    },
    /// A reproduction ([`crate::evaluation::reproduce`]) left the finite numbers: the model's
    /// velocity overflowed or was NaN along it.
    #[error("the reproduction is not finite after step {step} (state {state:?})")]
    ReproductionNotFinite {
        /// The RK4 step.
        step: usize,
        /// The state reached (N entries).
        state: Vec<f64>,
    },
    /// A computation's finite input overflows f64 on the way (a sum, a product, the data of a
    /// convex step): the values are too large.
    #[error("{step}: the data are too large for f64 (a sum or product overflows)")]
    Overflow {
        /// Which computation.
        step: &'static str,
    },
}

/// "1 to 8", or "at least 1" where there is no maximum.
fn count_range(min: &usize, max: &usize) -> String {
    if *max == usize::MAX {
        format!("at least {min}")
    } else {
        format!("{min} to {max}")
    }
}

/// `value` must be finite and > 0.
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::OutOfRange {
            what,
            value,
            expected: "finite and > 0",
        })
    }
}

/// `value` must be finite and >= 0.
pub(crate) fn check_non_negative(what: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::OutOfRange {
            what,
            value,
            expected: "finite and >= 0",
        })
    }
}

/// `value` must lie in `min..=max`.
pub(crate) fn check_count(
    what: &'static str,
    value: usize,
    min: usize,
    max: usize,
) -> Result<(), Error> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(Error::CountOutOfRange {
            what,
            value,
            min,
            max,
        })
    }
}
