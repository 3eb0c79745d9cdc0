//! The error type of the ds-models crate.

/// Why a DS or a certificate was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An input that must be finite contains NaN or infinity.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A rate or gain that must be strictly positive is not.
    #[error("{what} must be positive, found {value}")]
    NotPositive {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// The system matrix has an eigenvalue with non-negative real part: not exponentially stable.
    #[error("system is not exponentially stable: an eigenvalue has real part {max_real_part}")]
    UnstableSystem {
        /// The largest real part among the eigenvalues.
        max_real_part: f64,
    },
    /// A matrix that must be symmetric is not.
    #[error("{what} is not symmetric (largest |M - M^T| entry {asymmetry})")]
    NotSymmetric {
        /// The offending matrix.
        what: &'static str,
        /// max |M_ij - M_ji|.
        asymmetry: f64,
    },
    /// A matrix that must be positive definite is not.
    #[error("{what} is not positive definite (smallest eigenvalue {min_eigenvalue})")]
    NotPositiveDefinite {
        /// The offending matrix.
        what: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// The certificate does not hold for this DS: V_L_dot + alpha_L V_L reaches a positive value.
    #[error(
        "stability certificate violated: V_L_dot + alpha_L V_L reaches {worst} (must be <= 0)"
    )]
    CertificateViolated {
        /// The largest value found of V_L_dot + alpha_L V_L (per unit ||x - x*||^2 for linear DS).
        worst: f64,
    },
    /// The certificate is centred on another point than the DS attractor.
    #[error("certificate is centred {distance} away from the attractor")]
    AttractorMismatch {
        /// ||x*_certificate - x*_ds||.
        distance: f64,
    },
    /// The LPV-DS parameter lists have different lengths (or none).
    #[error("LPV-DS needs as many priors, means, covariances and matrices (found {priors}, {means}, {covariances}, {matrices})")]
    ComponentCount {
        /// Number of priors.
        priors: usize,
        /// Number of means.
        means: usize,
        /// Number of covariances.
        covariances: usize,
        /// Number of matrices.
        matrices: usize,
    },
    /// A network's layers do not fit together (or exceed the inference limits).
    #[error("{what}: {detail}")]
    NetworkShape {
        /// The network.
        what: &'static str,
        /// What does not fit.
        detail: String,
    },
    /// A hidden-to-hidden weight of an input-convex network is negative, so it is not convex.
    #[error(
        "ICNN hidden layer U_{layer} has a negative weight {value}: the network is not convex"
    )]
    NegativeIcnnWeight {
        /// k of U_k.
        layer: usize,
        /// The weight.
        value: f64,
    },
    /// A check that needs the quadratic form V_L = (x - x*)^T P (x - x*) was given a learned V_L.
    #[error("this needs a quadratic Lyapunov function, the certificate has a learned one")]
    NotQuadratic,
    /// A slice has the wrong length.
    #[error("{what} has length {found}, expected {expected}")]
    LengthMismatch {
        /// The slice.
        what: &'static str,
        /// The length needed.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// The GMM priors of an LPV-DS do not sum to 1.
    #[error("GMM priors must sum to 1, they sum to {sum}")]
    PriorsNotNormalised {
        /// Their sum.
        sum: f64,
    },
    /// The Lyapunov equation's solution P overflows or is not positive definite although A is
    /// Hurwitz: A is too far from normal (or too close to unstable) for a certificate in f64.
    #[error("the Lyapunov equation A^T P + P A = -Q has no usable solution in f64 (A is Hurwitz, max real part {max_real_part}, but P {defect})")]
    IllConditionedLyapunov {
        /// The largest real part of A's eigenvalues (negative).
        max_real_part: f64,
        /// What is wrong with P.
        defect: &'static str,
    },
    /// The Lyapunov equation A^T P + P A = -Q has no unique solution.
    #[error("the Lyapunov equation A^T P + P A = -Q is singular for this A")]
    SingularLyapunovEquation,
    /// A certificate cannot be derived from samples without a state away from the attractor.
    #[error("no sampled state away from the attractor to derive the certificate on")]
    NoSamples,
    /// A sample grid would hold more states than [`crate::MAX_SAMPLE_STATES`].
    #[error(
        "a grid of {per_axis} states per axis in {dimension} dimensions exceeds {limit} states"
    )]
    TooManySamples {
        /// States per axis asked for.
        per_axis: usize,
        /// The state dimension N.
        dimension: usize,
        /// [`crate::MAX_SAMPLE_STATES`].
        limit: usize,
    },
}
