//! The frame in which parry sees a shape: divided by a power of two so that it has unit size,
//! and moved to the centre of its bounding box when it lies far from the origin (docs/math.md,
//! "Non-finite values").
//!
//! parry squares coordinates (its projections overflow above ~1e154 and its inside tests lose
//! their sign beyond ~1e16 shape sizes); in this frame the shape has unit size and lies within
//! [`NEAR_ORIGIN`] units of the origin whatever its coordinates, the scaling is exact (a shape
//! near the origin is not moved, so that ordinary shapes see no rounding), and parry is only
//! queried within [`FAR_FIELD`] units.
//! Farther away the signed distance is computed from the support function: with D = ||x - o||,
//! u = (x - o) / D and s(u) = max over the vertices v of u . (v - o),
//! D - s(u) <= dist(x, S) <= D - s(u) + R^2 / (2 D) (to leading order) for a shape within R of
//! o; R is at most 30 frame units and D at least 2^40, a relative error below 1e-21.

use crate::finite::{norm, power_of_two_scale, unit};
use crate::{Error, SafetyValue};
use nalgebra::SVector;

/// Beyond this many frame units (|x_i| in the frame) h is computed from the support function.
pub(crate) const FAR_FIELD: f64 = (1u64 << 40) as f64;
/// A shape whose bounding-box centre lies within this many frame units of the origin is not
/// moved (its frame coordinates stay below 17).
const NEAR_ORIGIN: f64 = 16.0;
/// Distances below this (in frame units) are treated as "on the surface", where the projection
/// gives no direction and the gradient is taken by central differences instead.
const ON_SURFACE: f64 = 1e-12;
/// Step of those central differences (frame units).
const SURFACE_STEP: f64 = 1e-7;
/// Squared lengths (frame units) below this are negligible features: an edge shorter than 1e-140
/// of the shape's extent, a triangle whose cross product is below 1e-140 of the extent squared.
pub(crate) const MIN_FEATURE_SQUARED: f64 = 1e-280;

/// A signed distance in frame units and its gradient (a unit vector, or zero where the local
/// query gives no direction).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Local<const N: usize> {
    pub value: f64,
    pub gradient: SVector<f64, N>,
}

/// The frame of a parry-backed shape and the shape's vertices in it.
#[derive(Clone, Debug)]
pub(crate) struct Frame<const N: usize> {
    /// o: the origin of the frame (world): zero, or the centre of the bounding box.
    origin: SVector<f64, N>,
    /// A power of two, above the largest half extent of the bounding box.
    scale: f64,
    /// The bounding box in the frame.
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    /// The vertices in the frame, for the support function.
    vertices: Vec<SVector<f64, N>>,
}

impl<const N: usize> Frame<N> {
    /// The frame of a non-empty set of finite points within [`crate::MAX_COORDINATE`] (of the
    /// shape `what`; `extent` names its size in errors); an error if they coincide or span less
    /// than `f64::MIN_POSITIVE`.
    pub(crate) fn new(
        what: &'static str,
        extent_name: &'static str,
        points: &[SVector<f64, N>],
    ) -> Result<Self, Error> {
        let mut lo = points[0];
        let mut hi = points[0];
        for p in points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        // Halves first: no overflow for any finite coordinates.
        let centre = lo * 0.5 + hi * 0.5;
        let extent = (hi * 0.5 - lo * 0.5).max();
        if extent == 0.0 {
            return Err(Error::Degenerate {
                what,
                reason: "all points coincide",
            });
        }
        if extent < f64::MIN_POSITIVE {
            return Err(Error::TooSmall {
                what: extent_name,
                value: extent,
                limit: f64::MIN_POSITIVE,
            });
        }
        let scale = power_of_two_scale(extent);
        let origin = if centre.amax() <= NEAR_ORIGIN * scale {
            SVector::zeros()
        } else {
            centre
        };
        let vertices: Vec<_> = points.iter().map(|p| (p - origin) / scale).collect();
        let (mut lower, mut upper) = (vertices[0], vertices[0]);
        for v in &vertices {
            lower = lower.inf(v);
            upper = upper.sup(v);
        }
        Ok(Self {
            origin,
            scale,
            lower,
            upper,
            vertices,
        })
    }

    /// The frame's unit (world length): a power of two between the largest half extent of the
    /// bounding box and twice that.
    pub(crate) fn scale(&self) -> f64 {
        self.scale
    }

    /// The shape's vertices in the frame, in the order given.
    pub(crate) fn vertices(&self) -> &[SVector<f64, N>] {
        &self.vertices
    }

    /// A world point in the frame (may be infinite where it overflows: then it is far).
    #[inline]
    fn to_frame(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        (x - self.origin) / self.scale
    }

    /// Whether a frame point lies in the shape's bounding box (outside it, the point is outside
    /// the shape, whatever parry's inside test says).
    #[inline]
    pub(crate) fn in_box(&self, y: &SVector<f64, N>) -> bool {
        (0..N).all(|i| self.lower[i] <= y[i] && y[i] <= self.upper[i])
    }

    /// h and grad h at a finite world state, given the shape's signed distance in the frame
    /// (valid within [`FAR_FIELD`]).
    pub(crate) fn evaluate(
        &self,
        x: &SVector<f64, N>,
        local: impl Fn(&SVector<f64, N>) -> Local<N>,
    ) -> SafetyValue<N> {
        let y = self.to_frame(x);
        if y.amax() > FAR_FIELD {
            return self.far_field(x);
        }
        let Local { value, gradient } = local(&y);
        let gradient = if value.abs() > ON_SURFACE {
            gradient
        } else {
            // On the surface h = 0 and its gradient is the outward normal: central differences
            // of the signed distance, which is linear across the surface, recover it.
            let mut g = SVector::<f64, N>::zeros();
            for i in 0..N {
                let mut e = SVector::<f64, N>::zeros();
                e[i] = SURFACE_STEP;
                g[i] = (local(&(y + e)).value - local(&(y - e)).value) / (2.0 * SURFACE_STEP);
            }
            g
        };
        SafetyValue {
            value: value * self.scale,
            gradient,
        }
    }

    /// h alone at a finite world state.
    pub(crate) fn value(
        &self,
        x: &SVector<f64, N>,
        local: impl Fn(&SVector<f64, N>) -> Local<N>,
    ) -> f64 {
        let y = self.to_frame(x);
        if y.amax() > FAR_FIELD {
            return self.far_field(x).value;
        }
        local(&y).value * self.scale
    }

    /// The far-field signed distance D - s(u) and the direction from the supporting vertex,
    /// computed on halved coordinates so that x - o cannot overflow.
    fn far_field(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        let (half_distance, u) = unit(&(x * 0.5 - self.origin * 0.5));
        let mut best = 0;
        let mut support = f64::NEG_INFINITY;
        for (k, v) in self.vertices.iter().enumerate() {
            let s = u.dot(v);
            if s > support {
                (best, support) = (k, s);
            }
        }
        let vertex = self.origin + self.vertices[best] * self.scale;
        let (_, gradient) = unit(&(x * 0.5 - vertex * 0.5));
        SafetyValue {
            value: 2.0 * (half_distance - 0.5 * self.scale * support),
            gradient,
        }
    }
}

/// The signed distance in the frame from a projection `p` of `y` and the inside flag.
#[inline]
pub(crate) fn from_projection<const N: usize>(
    y: &SVector<f64, N>,
    p: &SVector<f64, N>,
    inside: bool,
) -> Local<N> {
    let d = y - p;
    let dist = norm(&d);
    let sign = if inside { -1.0 } else { 1.0 };
    Local {
        value: sign * dist,
        gradient: if dist > 0.0 {
            d * sign / dist
        } else {
            SVector::zeros()
        },
    }
}
