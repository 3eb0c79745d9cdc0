//! Polygons, polyhedra, boxes, capsules and meshes, with exact signed distances.
//!
//! Non-convex 2-D outlines and 3-D triangle meshes are answered by parry's point projection
//! (parry works in glam vectors: we convert at this boundary with nalgebra's `convert-glam033`)
//! in the unit-sized [`Frame`] of each shape; convex polygons and polyhedra are the outline or
//! mesh of their hull (parry's GJK and EPA on the convex shape itself answered a far vertex for
//! points near an edge, and 0 where EPA failed). Constructors validate in the frame (no overflow
//! whatever the coordinates) and hand parry only input it handles: our own 2-D hull, a 3-D point
//! set its hull does not flatten, no edge or triangle negligible against the extent, outlines and
//! meshes whose pseudo-normals (parry's inside test) exist. Outside the bounding box a point is
//! outside whatever parry's inside test says. Boxes and capsules have closed-form signed
//! distances in any dimension; the tests check them against parry.

// Boxes and capsules need neither feature; the rest of the helpers serve the parry shapes.
#![cfg_attr(
    not(all(feature = "dim2", feature = "dim3")),
    allow(dead_code, unused_imports)
)]

use crate::finite::{
    all_finite, check_point, check_positive, curvature_with, evaluate_with, nan_value, norm,
    power_of_two_scale, unit, value_with,
};
use crate::frame::{from_projection, Frame, Local, MIN_FEATURE_SQUARED};
use crate::{Curvature, Error, SafetyFunction, SafetyValue, CONVEX};
#[cfg(feature = "dim2")]
use nalgebra::Vector2;
#[cfg(feature = "dim3")]
use nalgebra::Vector3;
use nalgebra::{SMatrix, SVector};
#[cfg(feature = "dim2")]
use parry2d_f64::query::PointQuery as _;
#[cfg(feature = "dim3")]
use parry3d_f64::query::PointQuery as _;
#[cfg(feature = "dim3")]
use std::collections::HashMap;

/// The most vertices an [`Outline`] (and so [`crate::StarShape::outline`]) takes: its validation
/// compares pairs of edges whose x-ranges overlap, O(n^2) in the worst case (a comb of long
/// edges at this limit: under a second, measured). A flower outline at the limit is within
/// r (2 pi / 16384)^2 / 8, about 2e-8 r, of the star.
#[cfg(feature = "dim2")]
pub const MAX_OUTLINE_VERTICES: usize = 1 << 14;
/// The most points a [`ConvexPolygon`] or [`ConvexPolyhedron`] takes (parry's 3-D hull is
/// quadratic in the worst case, and is checked against every point).
#[cfg(any(feature = "dim2", feature = "dim3"))]
pub const MAX_HULL_POINTS: usize = 1 << 16;
/// The most triangles an [`OrientedMesh`] takes (its validation keeps a map of every edge).
#[cfg(feature = "dim3")]
pub const MAX_MESH_TRIANGLES: usize = 1 << 20;
/// The smallest eigenvalue of the covariance of a polyhedron's points, normalised by their
/// bounding-box diagonal, that its hull keeps: parry's hull treats the points as flat below 1e-7
/// (and then returns a flat shape), so we reject with a margin of ten.
#[cfg(feature = "dim3")]
const MIN_POLYHEDRON_SPREAD: f64 = 1e-6;
/// How many times the 3-D hull is recomputed without points found on its edges.
#[cfg(feature = "dim3")]
const HULL_PASSES: usize = 16;
/// How far (relative to the extent) a point may lie outside the hull parry computed for it:
/// parry decides visibility at 100 ulps of its normalised coordinates, about 2e-14.
#[cfg(feature = "dim3")]
const HULL_TOLERANCE: f64 = 1e-12;
/// Two adjacent edges whose unit normals sum to less than this fold back onto each other (an
/// angle of 1e-9 rad): their vertex has no outward normal.
#[cfg(any(feature = "dim2", feature = "dim3"))]
const MIN_PSEUDO_NORMAL: f64 = 1e-9;

#[cfg(feature = "dim2")]
fn to_glam2(x: &Vector2<f64>) -> parry2d_f64::math::Vector {
    (*x).into()
}
#[cfg(feature = "dim2")]
fn from_glam2(x: parry2d_f64::math::Vector) -> Vector2<f64> {
    x.into()
}
#[cfg(feature = "dim3")]
fn to_glam3(x: &Vector3<f64>) -> parry3d_f64::math::Vector {
    (*x).into()
}
#[cfg(feature = "dim3")]
fn from_glam3(x: parry3d_f64::math::Vector) -> Vector3<f64> {
    x.into()
}

#[cfg(any(feature = "dim2", feature = "dim3"))]
fn check_all<const N: usize>(what: &'static str, pts: &[SVector<f64, N>]) -> Result<(), Error> {
    pts.iter().try_for_each(|p| check_point(what, p))
}

#[cfg(any(feature = "dim2", feature = "dim3"))]
fn check_count(
    what: &'static str,
    items: &'static str,
    found: usize,
    needed: usize,
    limit: usize,
) -> Result<(), Error> {
    if found < needed {
        return Err(Error::TooFew {
            what,
            items,
            needed,
            found,
        });
    }
    if found > limit {
        return Err(Error::TooMany {
            what,
            items,
            limit,
            found,
        });
    }
    Ok(())
}

/// The counter-clockwise convex hull (Andrew's monotone chain) of 2-D points, without collinear
/// or repeated vertices, as indices into `points`.
#[cfg(feature = "dim2")]
fn convex_hull_2d(points: &[Vector2<f64>]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        points[a]
            .x
            .total_cmp(&points[b].x)
            .then(points[a].y.total_cmp(&points[b].y))
    });
    let turn =
        |o: usize, a: usize, b: usize| (points[a] - points[o]).perp(&(points[b] - points[o]));
    let mut hull: Vec<usize> = Vec::with_capacity(points.len() + 1);
    // The lower chain left to right, then the upper one right to left; each chain's last point
    // starts the other one, so it is dropped.
    for &i in &order {
        while hull.len() >= 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], i) <= 0.0 {
            hull.pop();
        }
        hull.push(i);
    }
    hull.pop();
    let start = hull.len();
    for &i in order.iter().rev() {
        while hull.len() >= start + 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], i) <= 0.0
        {
            hull.pop();
        }
        hull.push(i);
    }
    hull.pop();
    // Drop vertices negligibly close to the previous one (a turn test cannot see them).
    let close = |i: usize, j: usize| (points[i] - points[j]).norm_squared() < MIN_FEATURE_SQUARED;
    let mut kept: Vec<usize> = Vec::with_capacity(hull.len());
    for &i in &hull {
        if kept.last().is_none_or(|&j| !close(i, j)) {
            kept.push(i);
        }
    }
    while kept.len() > 1 && close(kept[0], kept[kept.len() - 1]) {
        kept.pop();
    }
    kept
}

/// A 2-D convex polygon: the convex hull of the given points.
///
/// The hull is ours (parry's 2-D hull panics on repeated points and drops vertices turning by less
/// than 1.7e-4 rad); its boundary is answered as an [`Outline`].
#[derive(Clone, Debug)]
#[cfg(feature = "dim2")]
pub struct ConvexPolygon {
    /// The hull's vertices as given (world), counter-clockwise.
    hull: Vec<Vector2<f64>>,
    boundary: Outline,
}

#[cfg(feature = "dim2")]
impl ConvexPolygon {
    /// The convex hull of `points` (at least 3, at most [`MAX_HULL_POINTS`], finite and within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE), not all collinear, no two hull vertices closer
    /// than 1e-140 of the extent).
    pub fn new(points: &[Vector2<f64>]) -> Result<Self, Error> {
        const WHAT: &str = "convex polygon";
        check_count(WHAT, "points", points.len(), 3, MAX_HULL_POINTS)?;
        check_all("convex polygon point", points)?;
        // The hull in the frame, where the turn tests cannot overflow.
        let frame = Frame::new(WHAT, "convex polygon extent", points)?;
        let hull_ids = convex_hull_2d(frame.vertices());
        if hull_ids.len() < 3 {
            return Err(Error::Degenerate {
                what: WHAT,
                reason: "points are collinear",
            });
        }
        let hull: Vec<_> = hull_ids.iter().map(|&i| points[i]).collect();
        let boundary = Outline::build(&hull).map_err(|e| match e {
            // Only a hull with an angle below 1e-9 rad folds: a sliver of collinear points.
            Error::BadWinding { .. } => Error::Degenerate {
                what: WHAT,
                reason: "points are nearly collinear",
            },
            other => other,
        })?;
        Ok(Self { hull, boundary })
    }

    /// The hull's vertices, counter-clockwise.
    pub fn vertices(&self) -> Vec<Vector2<f64>> {
        self.hull.clone()
    }
}

#[cfg(feature = "dim2")]
impl SafetyFunction<2> for ConvexPolygon {
    fn evaluate(&self, x: &Vector2<f64>) -> SafetyValue<2> {
        self.boundary.evaluate(x)
    }
    fn value(&self, x: &Vector2<f64>) -> f64 {
        self.boundary.value(x)
    }
    /// The signed distance to a convex set is convex (docs/math.md, "Minimum search").
    fn curvature_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || Some(CONVEX))
    }
}

/// A 3-D convex polyhedron: the convex hull of the given points.
///
/// The hull is parry's (on a point set it does not flatten), its surface answered as an
/// [`OrientedMesh`] (parry's GJK and EPA on the convex shape itself answered a far vertex for
/// points near a face, and 0 where EPA failed).
#[derive(Clone, Debug)]
#[cfg(feature = "dim3")]
pub struct ConvexPolyhedron {
    boundary: OrientedMesh,
}

#[cfg(feature = "dim3")]
impl ConvexPolyhedron {
    /// The convex hull of `points` (at least 4, at most [`MAX_HULL_POINTS`], finite and within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE), spanning three dimensions: parry's hull
    /// flattens point sets whose covariance, normalised by their bounding-box diagonal, has an
    /// eigenvalue below 1e-7, about a slab thinner than 0.1% of its width; those below 1e-6 are
    /// rejected as coplanar).
    pub fn new(points: &[Vector3<f64>]) -> Result<Self, Error> {
        const WHAT: &str = "convex polyhedron";
        const COPLANAR: Error = Error::Degenerate {
            what: WHAT,
            reason: "points are coplanar (or too flat for parry's hull)",
        };
        check_count(WHAT, "points", points.len(), 4, MAX_HULL_POINTS)?;
        check_all("convex polyhedron point", points)?;
        let frame = Frame::new(WHAT, "convex polyhedron extent", points)?;
        let local = frame.vertices();
        if spread(local) <= MIN_POLYHEDRON_SPREAD {
            return Err(COPLANAR);
        }
        let (corners, triangles) = hull_3d(local).ok_or(COPLANAR)?;
        let corners: Vec<_> = corners.iter().map(|&i| points[i]).collect();
        let boundary = OrientedMesh::new(&corners, &triangles).map_err(|e| match e {
            Error::OpenMesh { .. } | Error::TooFew { .. } => COPLANAR,
            other => other,
        })?;
        // parry's hull was measured to leave out points by 7e-11 of its size in clusters of
        // nearly coincident points: such a hull is not the one asked for.
        let extent = frame.scale();
        for p in points {
            let h = boundary.value(p);
            if h.is_nan() || h > HULL_TOLERANCE * extent {
                return Err(Error::Degenerate {
                    what: WHAT,
                    reason: "parry's hull leaves out some points (nearly coincident points?)",
                });
            }
        }
        Ok(Self { boundary })
    }
}

/// parry's 3-D hull of `points` as the indices of its vertices and outward triangles over them.
///
/// parry keeps points that lie on a hull edge as vertices of zero-area triangles (where its inside
/// test has no normal); such a point is no extreme point, so it is left out and the hull computed
/// again, until no triangle is negligible (at most [`HULL_PASSES`] times).
#[cfg(feature = "dim3")]
fn hull_3d(points: &[Vector3<f64>]) -> Option<(Vec<usize>, Vec<[u32; 3]>)> {
    let mut kept: Vec<usize> = (0..points.len()).collect();
    for _ in 0..HULL_PASSES {
        let glam: Vec<_> = kept.iter().map(|&i| to_glam3(&points[i])).collect();
        let (vertices, triangles) = parry3d_f64::transformation::try_convex_hull(&glam).ok()?;
        // parry returns some of the points given, bit for bit: map them back.
        let mut given: HashMap<[u64; 3], usize> = HashMap::new();
        for &i in &kept {
            let p = points[i];
            given.entry([p.x, p.y, p.z].map(f64::to_bits)).or_insert(i);
        }
        let corners = vertices
            .iter()
            .map(|v| given.get(&[v.x, v.y, v.z].map(f64::to_bits)).copied())
            .collect::<Option<Vec<usize>>>()?;
        let corner = |t: &[u32; 3]| -> Option<[Vector3<f64>; 3]> {
            let mut c = [Vector3::zeros(); 3];
            for k in 0..3 {
                c[k] = points[*corners.get(t[k] as usize)?];
            }
            Some(c)
        };
        let mut volume6 = 0.0;
        let mut on_edges: Vec<usize> = Vec::new();
        for t in &triangles {
            let [p, q, r] = corner(t)?;
            if (q - p).cross(&(r - p)).norm_squared() < MIN_FEATURE_SQUARED {
                // The vertex opposite the longest side lies on it.
                let sides = [
                    (q - r).norm_squared(),
                    (r - p).norm_squared(),
                    (p - q).norm_squared(),
                ];
                let k = (0..3)
                    .max_by(|&a, &b| sides[a].total_cmp(&sides[b]))
                    .unwrap_or(0);
                on_edges.push(corners[t[k] as usize]);
            }
            volume6 += p.dot(&q.cross(&r));
        }
        if on_edges.is_empty() {
            // Quickhull's winding is outward; a closed hull with it inward is flipped.
            let triangles = if volume6 < 0.0 {
                triangles.iter().map(|t| [t[0], t[2], t[1]]).collect()
            } else {
                triangles
            };
            return Some((corners, triangles));
        }
        kept.retain(|i| !on_edges.contains(i));
        if kept.len() < 4 {
            return None;
        }
    }
    None
}

/// The smallest eigenvalue of the covariance of `points` normalised by their bounding-box
/// diagonal, as parry's hull measures flatness.
#[cfg(feature = "dim3")]
fn spread(points: &[Vector3<f64>]) -> f64 {
    let (mut lo, mut hi) = (points[0], points[0]);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let diagonal = norm(&(hi - lo));
    let centre = (lo + hi) * 0.5;
    let normalised: Vec<_> = points.iter().map(|p| (p - centre) / diagonal).collect();
    let mean = normalised.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let cov = normalised
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>()
        / points.len() as f64;
    cov.symmetric_eigenvalues().min()
}

#[cfg(feature = "dim3")]
impl SafetyFunction<3> for ConvexPolyhedron {
    fn evaluate(&self, x: &Vector3<f64>) -> SafetyValue<3> {
        self.boundary.evaluate(x)
    }
    fn value(&self, x: &Vector3<f64>) -> f64 {
        self.boundary.value(x)
    }
    /// The signed distance to a convex set is convex (docs/math.md, "Minimum search").
    fn curvature_on_ball(&self, centre: &SVector<f64, 3>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || Some(CONVEX))
    }
}

/// An oriented box in any dimension: centre, half extents, and a rotation whose columns are the
/// box axes in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cuboid<const N: usize> {
    centre: SVector<f64, N>,
    half_extents: SVector<f64, N>,
    rotation: SMatrix<f64, N, N>,
}

impl<const N: usize> Cuboid<N> {
    /// An axis-aligned box.
    pub fn axis_aligned(
        centre: SVector<f64, N>,
        half_extents: SVector<f64, N>,
    ) -> Result<Self, Error> {
        Self::new(centre, half_extents, SMatrix::identity())
    }

    /// A box whose axes are the columns of `rotation` (orthonormal to 1e-9; a box is symmetric, so a
    /// reflection is accepted); centre and half extents within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE).
    pub fn new(
        centre: SVector<f64, N>,
        half_extents: SVector<f64, N>,
        rotation: SMatrix<f64, N, N>,
    ) -> Result<Self, Error> {
        check_point("cuboid centre", &centre)?;
        for h in half_extents.iter() {
            check_positive("cuboid half extent", *h)?;
        }
        if rotation.iter().any(|v| !v.is_finite()) {
            return Err(Error::NotFinite {
                what: "cuboid rotation",
            });
        }
        let defect = (rotation.transpose() * rotation - SMatrix::<f64, N, N>::identity()).norm();
        if defect > 1e-9 {
            return Err(Error::Degenerate {
                what: "cuboid",
                reason: "rotation is not orthonormal",
            });
        }
        Ok(Self {
            centre,
            half_extents,
            rotation,
        })
    }
}

impl<const N: usize> SafetyFunction<N> for Cuboid<N> {
    /// The box signed distance: q = |local| - half extents; outside ||max(q, 0)||, inside max_i q_i.
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let offset = x - self.centre;
            if !all_finite(&offset) {
                // The distance exceeds f64::MAX (and max(NaN, 0) below would drop a NaN).
                return nan_value();
            }
            let local = self.rotation.transpose() * offset;
            let q = local.abs() - self.half_extents;
            let outside = q.map(|v| v.max(0.0));
            let out_norm = norm(&outside);
            let mut local_gradient = SVector::<f64, N>::zeros();
            let value = if out_norm > 0.0 {
                for i in 0..N {
                    local_gradient[i] = outside[i] / out_norm * local[i].signum();
                }
                out_norm
            } else {
                // Inside (or on a face): the nearest face is the largest q_i; lowest index on ties.
                let mut k = 0;
                for i in 1..N {
                    if q[i] > q[k] {
                        k = i;
                    }
                }
                local_gradient[k] = if local[k] >= 0.0 { 1.0 } else { -1.0 };
                q[k]
            };
            SafetyValue {
                value,
                gradient: self.rotation * local_gradient,
            }
        })
    }
    /// The signed distance to a convex set is convex (docs/math.md, "Minimum search").
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || Some(CONVEX))
    }
}

/// A capsule in any dimension: the points within `radius` of the segment from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule<const N: usize> {
    a: SVector<f64, N>,
    b: SVector<f64, N>,
    radius: f64,
    /// (b - a) / 2^k, with 2^k a power of two near ||b - a||_inf (so its squared norm, about 1,
    /// neither overflows nor underflows), and 2^k; zero and 1 for a = b.
    axis: SVector<f64, N>,
    axis_scale: f64,
}

impl<const N: usize> Capsule<N> {
    /// A capsule around the segment a-b (a may equal b: a ball); end points and radius within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE).
    pub fn new(a: SVector<f64, N>, b: SVector<f64, N>, radius: f64) -> Result<Self, Error> {
        check_point("capsule end point", &a)?;
        check_point("capsule end point", &b)?;
        check_positive("capsule radius", radius)?;
        let ab = b - a;
        let longest = ab.amax();
        let axis_scale = if longest >= f64::MIN_POSITIVE {
            power_of_two_scale(longest)
        } else {
            1.0
        };
        Ok(Self {
            a,
            b,
            radius,
            axis: ab / axis_scale,
            axis_scale,
        })
    }
}

impl<const N: usize> SafetyFunction<N> for Capsule<N> {
    /// t = (x - a) . (b - a) / ||b - a||^2 clamped to [0, 1], computed with the scaled axis: the
    /// same number (power-of-two scalings are exact) without the overflow of ||b - a||^2.
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let len2 = self.axis.norm_squared();
            let t = if len2 > 0.0 {
                ((x - self.a).dot(&self.axis) / len2 / self.axis_scale).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d = x - (self.a + t * (self.b - self.a));
            let (dist, gradient) = unit(&d);
            SafetyValue {
                value: dist - self.radius,
                gradient,
            }
        })
    }

    /// h + radius is the distance to the segment (a convex set), smooth away from it, inside the
    /// capsule as outside.
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || Some(CONVEX))
    }
}

/// A 2-D non-convex obstacle given by its boundary: a closed, simple, counter-clockwise polygon.
///
/// Backed by a parry `Polyline` with the `ORIENTED` flag, whose inside test uses pseudo-normals and
/// is exact; parry's 2-D `TriMesh` was measured to give wrong distances inside (up to 0.43), so it is
/// not used.
#[derive(Clone, Debug)]
#[cfg(feature = "dim2")]
pub struct Outline {
    frame: Frame<2>,
    shape: parry2d_f64::shape::Polyline,
}

#[cfg(feature = "dim2")]
impl Outline {
    /// The polygon through `vertices` in counter-clockwise order (the last joins the first): at
    /// least 3 and at most [`MAX_OUTLINE_VERTICES`], finite and within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE); no edge shorter than 1e-140 of the outline's
    /// extent, no two edges crossing or touching, no vertex where the boundary folds back.
    pub fn new(vertices: &[Vector2<f64>]) -> Result<Self, Error> {
        check_count(
            "outline",
            "vertices",
            vertices.len(),
            3,
            MAX_OUTLINE_VERTICES,
        )?;
        check_all("outline vertex", vertices)?;
        Self::build(vertices)
    }

    /// [`Outline::new`] for vertices already counted and checked.
    fn build(vertices: &[Vector2<f64>]) -> Result<Self, Error> {
        let n = vertices.len();
        let frame = Frame::new("outline", "outline extent", vertices)?;
        // Every test below runs in the frame, where coordinates are at most 1.
        let v = frame.vertices();
        let area2: f64 = (0..n)
            .map(|i| {
                let (p, q) = (v[i], v[(i + 1) % n]);
                p.x * q.y - q.x * p.y
            })
            .sum();
        if area2 <= 0.0 {
            return Err(Error::BadWinding {
                reason: "signed area is not positive (clockwise or degenerate)",
            });
        }
        for i in 0..n {
            let length2 = (v[(i + 1) % n] - v[i]).norm_squared();
            if length2 < MIN_FEATURE_SQUARED {
                return Err(Error::TooSmall {
                    what: "edge length relative to the extent",
                    value: length2.sqrt(),
                    limit: MIN_FEATURE_SQUARED.sqrt(),
                });
            }
        }
        for i in 0..n {
            let (p, q, r) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
            let (e1, e2) = ((q - p) / norm(&(q - p)), (r - q) / norm(&(r - q)));
            if (e1 + e2).norm() < MIN_PSEUDO_NORMAL {
                return Err(Error::BadWinding {
                    reason: "the boundary folds back onto itself at a vertex",
                });
            }
        }
        if self_intersects(v) {
            return Err(Error::BadWinding {
                reason: "edges cross or touch",
            });
        }
        let pts: Vec<_> = v.iter().map(to_glam2).collect();
        let indices: Vec<[u32; 2]> = (0..n as u32).map(|i| [i, (i + 1) % n as u32]).collect();
        let shape = parry2d_f64::shape::Polyline::with_flags(
            pts,
            Some(indices),
            parry2d_f64::shape::PolylineFlags::ORIENTED,
        );
        let normals_exist = shape
            .pseudo_normals()
            .is_some_and(|normals| normals.iter().all(|m| m.length() > 0.5));
        if !normals_exist {
            return Err(Error::BadWinding {
                reason: "a vertex has no outward normal",
            });
        }
        Ok(Self { frame, shape })
    }

    fn local(&self, y: &Vector2<f64>) -> Local<2> {
        let proj = self.shape.project_local_point(to_glam2(y), false);
        let inside = proj.is_inside && self.frame.in_box(y);
        from_projection(y, &from_glam2(proj.point), inside)
    }
}

/// Whether two non-adjacent edges of the closed polygon intersect or touch (at construction only):
/// edges are swept by their lowest x and compared only while their x-ranges overlap.
#[cfg(feature = "dim2")]
fn self_intersects(v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).perp(&(b - o));
    let seg_hit = |p1: Vector2<f64>, p2: Vector2<f64>, q1: Vector2<f64>, q2: Vector2<f64>| {
        let d1 = cross(q1, q2, p1);
        let d2 = cross(q1, q2, p2);
        let d3 = cross(p1, p2, q1);
        let d4 = cross(p1, p2, q2);
        if d1 * d2 > 0.0 || d3 * d4 > 0.0 {
            return false;
        }
        if d1 == 0.0 && d2 == 0.0 {
            // Collinear: they meet only if their extents along the line overlap.
            let (lo, hi) = (p1.inf(&p2), p1.sup(&p2));
            let (qlo, qhi) = (q1.inf(&q2), q1.sup(&q2));
            return lo.x <= qhi.x && qlo.x <= hi.x && lo.y <= qhi.y && qlo.y <= hi.y;
        }
        true
    };
    let x_range = |i: usize| {
        let (a, b) = (v[i].x, v[(i + 1) % n].x);
        (a.min(b), a.max(b))
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x_range(a).0.total_cmp(&x_range(b).0));
    for (k, &i) in order.iter().enumerate() {
        let (_, i_hi) = x_range(i);
        for &j in &order[k + 1..] {
            if x_range(j).0 > i_hi {
                break;
            }
            let (lo, hi) = (i.min(j), i.max(j));
            let adjacent = hi == lo + 1 || (lo == 0 && hi == n - 1);
            if !adjacent && seg_hit(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

#[cfg(feature = "dim2")]
impl SafetyFunction<2> for Outline {
    fn evaluate(&self, x: &Vector2<f64>) -> SafetyValue<2> {
        evaluate_with(x, |x| self.frame.evaluate(x, |y| self.local(y)))
    }
    fn value(&self, x: &Vector2<f64>) -> f64 {
        value_with(x, |x| self.frame.value(x, |y| self.local(y)))
    }
}

/// A 3-D obstacle given by a closed triangle mesh with outward (counter-clockwise seen from
/// outside) triangles; parry's `TriMesh` with the `ORIENTED` flag answers inside/outside by
/// pseudo-normals.
#[derive(Clone, Debug)]
#[cfg(feature = "dim3")]
pub struct OrientedMesh {
    frame: Frame<3>,
    shape: parry3d_f64::shape::TriMesh,
}

#[cfg(feature = "dim3")]
impl OrientedMesh {
    /// A mesh from vertices and triangles (at least 4, at most [`MAX_MESH_TRIANGLES`]); it must
    /// be closed (every edge shared by exactly two triangles, in opposite directions), enclose a
    /// positive volume, and have no negligible triangle (doubled area below 1e-140 of the mesh's
    /// extent squared) and no edge where the surface folds back onto itself. Vertices no triangle
    /// uses are ignored (they must still be finite and within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE)).
    pub fn new(vertices: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Result<Self, Error> {
        const WHAT: &str = "oriented mesh";
        check_count(WHAT, "triangles", triangles.len(), 4, MAX_MESH_TRIANGLES)?;
        check_all("mesh vertex", vertices)?;
        for t in triangles {
            for &i in t {
                if i as usize >= vertices.len() {
                    return Err(Error::IndexOutOfRange {
                        index: i,
                        vertices: vertices.len(),
                    });
                }
            }
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                return Err(Error::Degenerate {
                    what: WHAT,
                    reason: "a triangle repeats a vertex",
                });
            }
        }
        let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
        for t in triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &count) in &directed {
            if count != 1 || directed.get(&(b, a)) != Some(&1) {
                return Err(Error::OpenMesh {
                    reason: format!("edge {a}-{b} is not shared by exactly two opposite triangles"),
                });
            }
        }
        // The used vertices, renumbered in order of first use.
        let mut renumber: HashMap<u32, u32> = HashMap::new();
        let mut used: Vec<Vector3<f64>> = Vec::new();
        let compact: Vec<[u32; 3]> = triangles
            .iter()
            .map(|t| {
                t.map(|i| {
                    *renumber.entry(i).or_insert_with(|| {
                        used.push(vertices[i as usize]);
                        (used.len() - 1) as u32
                    })
                })
            })
            .collect();
        let frame = Frame::new(WHAT, "oriented mesh extent", &used)?;
        let local = frame.vertices();
        let corners = |t: &[u32; 3]| t.map(|i| local[i as usize]);
        let mut volume6 = 0.0;
        for t in &compact {
            let [p, q, r] = corners(t);
            let doubled_area = (q - p).cross(&(r - p)).norm_squared();
            if doubled_area < MIN_FEATURE_SQUARED {
                return Err(Error::TooSmall {
                    what: "triangle's doubled area relative to the extent squared",
                    value: doubled_area.sqrt(),
                    limit: MIN_FEATURE_SQUARED.sqrt(),
                });
            }
            volume6 += p.dot(&q.cross(&r));
        }
        if volume6 <= 0.0 {
            return Err(Error::OpenMesh {
                reason: "enclosed volume is not positive: triangles face inwards".into(),
            });
        }
        let pts: Vec<_> = local.iter().map(to_glam3).collect();
        let shape = parry3d_f64::shape::TriMesh::with_flags(
            pts,
            compact,
            parry3d_f64::shape::TriMeshFlags::ORIENTED,
        )
        .map_err(|e| Error::OpenMesh {
            reason: e.to_string(),
        })?;
        // parry's inside test is the sign along these; a zero one (a fold) answers "inside".
        let normals_exist = shape.pseudo_normals().is_some_and(|normals| {
            let long = |v: &parry3d_f64::math::Vector| v.length() >= MIN_PSEUDO_NORMAL;
            normals.vertices_pseudo_normal.iter().all(long)
                && normals.edges_pseudo_normal.iter().flatten().all(long)
        });
        if !normals_exist {
            return Err(Error::OpenMesh {
                reason: "the surface folds back onto itself (an edge or vertex has no outward \
                         normal)"
                    .into(),
            });
        }
        Ok(Self { frame, shape })
    }

    fn local(&self, y: &Vector3<f64>) -> Local<3> {
        let proj = self.shape.project_local_point(to_glam3(y), false);
        let inside = proj.is_inside && self.frame.in_box(y);
        from_projection(y, &from_glam3(proj.point), inside)
    }
}

#[cfg(feature = "dim3")]
impl SafetyFunction<3> for OrientedMesh {
    fn evaluate(&self, x: &Vector3<f64>) -> SafetyValue<3> {
        evaluate_with(x, |x| self.frame.evaluate(x, |y| self.local(y)))
    }
    fn value(&self, x: &Vector3<f64>) -> f64 {
        value_with(x, |x| self.frame.value(x, |y| self.local(y)))
    }
}
