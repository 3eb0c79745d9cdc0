//! The crate's one error type.

/// What went wrong building a chain, checking settings or limits, or evaluating on bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The URDF text did not parse (the parser's message).
    #[error("the URDF does not parse: {message}")]
    Urdf {
        /// urdf-rs's message.
        message: String,
    },
    /// A link named for the chain is not in the URDF.
    #[error("the URDF has no link `{name}`")]
    MissingLink {
        /// The link's name.
        name: String,
    },
    /// No chain of joints leads from the base link to the flange link.
    #[error("no chain of joints leads from link `{base}` to link `{flange}`")]
    NoChain {
        /// The base link.
        base: String,
        /// The flange link.
        flange: String,
    },
    /// The chain has another number of movable joints than the crate's seven.
    #[error("the chain has {found} revolute joints, expected {expected}")]
    WrongJointCount {
        /// [`crate::JOINTS`].
        expected: usize,
        /// Revolute joints found between base and flange.
        found: usize,
    },
    /// A joint on the chain is neither revolute nor fixed.
    #[error("joint `{joint}` is {kind}: only revolute and fixed joints are supported")]
    UnsupportedJoint {
        /// The joint's name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A revolute joint has no `<limit>` element.
    #[error("revolute joint `{joint}` has no <limit> (position and velocity limits are required)")]
    MissingLimit {
        /// The joint's name.
        joint: String,
    },
    /// A limit is not finite, not positive, or the range is empty.
    #[error("joint {joint}: {what} = {value} is not a valid limit")]
    InvalidLimit {
        /// The joint's name (URDF) or its index (1-based, as "joint 3").
        joint: String,
        /// Which limit.
        what: &'static str,
        /// The offending number.
        value: f64,
    },
    /// A joint's axis is zero or not finite.
    #[error("joint `{joint}` has a zero or non-finite axis")]
    InvalidAxis {
        /// The joint's name.
        joint: String,
    },
    /// An input or setting is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// What.
        what: &'static str,
    },
    /// A setting is outside its documented range.
    #[error("{what} = {value} is outside its range ({range})")]
    InvalidSetting {
        /// The setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The documented range.
        range: &'static str,
    },
    /// A joint position is outside the limits it must start within.
    #[error("joint {joint} (1-based) at {position} rad is outside [{lower}, {upper}]")]
    OutsideLimits {
        /// 1-based joint index.
        joint: usize,
        /// The position, rad.
        position: f64,
        /// Lower limit, rad.
        lower: f64,
        /// Upper limit, rad.
        upper: f64,
    },
    /// [`crate::solve_pose`] did not meet its tolerances (a pose out of reach, or one a joint
    /// limit blocks).
    #[error(
        "no configuration reaches the pose within {iterations} iterations: {position_error} m and \
         {orientation_error} rad off"
    )]
    Unreachable {
        /// The remaining TCP position error, m.
        position_error: f64,
        /// The remaining orientation error, rad.
        orientation_error: f64,
        /// Iterations spent (fewer than the limit when the damped step could not be solved).
        iterations: usize,
    },
}

/// Fails with [`Error::NotFinite`] unless every entry of `values` is finite.
pub(crate) fn check_finite<'a>(
    what: &'static str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<(), Error> {
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}

/// Fails unless `value` is finite and positive.
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), Error> {
    if !value.is_finite() {
        return Err(Error::NotFinite { what });
    }
    if value <= 0.0 {
        return Err(Error::InvalidSetting {
            what,
            value,
            range: "> 0",
        });
    }
    Ok(())
}
