//! The error type of the geometry crate.

/// What can be wrong with the input of a shape constructor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A number or vector that must be finite is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A length, gain or count that must be strictly positive is not.
    #[error("{what} must be positive, found {value}")]
    NotPositive {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A coordinate, length or margin beyond the range in which the crate is exact
    /// ([`MAX_COORDINATE`](crate::MAX_COORDINATE)).
    #[error("{what} is {value:e}, beyond the limit {limit:e}")]
    TooLarge {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
        /// The largest magnitude accepted.
        limit: f64,
    },
    /// A size below what the computation can resolve (a shape spanning less than
    /// `f64::MIN_POSITIVE`, an edge or a triangle negligible against the shape's extent, a softmin
    /// sharpness whose error bound would overflow).
    #[error("{what} is {value:e}, below the limit {limit:e}")]
    TooSmall {
        /// The offending input.
        what: &'static str,
        /// The value given (or derived from the input).
        value: f64,
        /// The smallest value accepted.
        limit: f64,
    },
    /// A star shape's radius r(phi) reaches zero or below for some angle.
    #[error("star-shaped radius must stay positive, its minimum is {min_radius}")]
    RadiusNotPositive {
        /// min over phi of r(phi).
        min_radius: f64,
    },
    /// Too few vertices or faces for the shape.
    #[error("{what} needs at least {needed} {items}, found {found}")]
    TooFew {
        /// The shape.
        what: &'static str,
        /// What is counted.
        items: &'static str,
        /// The minimum accepted.
        needed: usize,
        /// The number given.
        found: usize,
    },
    /// More vertices than a shape accepts (see the limit's constant).
    #[error("{what} takes at most {limit} {items}, found {found}")]
    TooMany {
        /// The shape.
        what: &'static str,
        /// What is counted.
        items: &'static str,
        /// The maximum accepted.
        limit: usize,
        /// The number given.
        found: usize,
    },
    /// The points do not span the dimension (collinear polygon, flat polyhedron).
    #[error("{what} is degenerate: {reason}")]
    Degenerate {
        /// The shape.
        what: &'static str,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A 2-D outline is wound clockwise (its signed area is negative) or crosses itself.
    #[error("outline must be a simple counter-clockwise polygon: {reason}")]
    BadWinding {
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A triangle index points past the vertex list.
    #[error("index {index} is out of range for {vertices} vertices")]
    IndexOutOfRange {
        /// The offending index.
        index: u32,
        /// The number of vertices.
        vertices: usize,
    },
    /// The triangle mesh is not closed and consistently oriented, so its inside is undefined.
    #[error("triangle mesh is not a closed oriented surface: {reason}")]
    OpenMesh {
        /// Why it was rejected.
        reason: String,
    },
    /// A union was given no member.
    #[error("a union needs at least one obstacle")]
    EmptyUnion,
}
