//! Polygons, polyhedra, boxes, capsules and meshes, with exact signed distances.
//!
//! Convex polygons/polyhedra, non-convex 2-D outlines and 3-D triangle meshes are answered by
//! parry's point projection (parry works in glam vectors: we convert at this boundary with
//! nalgebra's `convert-glam033`). Boxes and capsules have closed-form signed distances in any
//! dimension; the tests check them against parry.

use crate::{
    check_finite, check_positive, convex_exterior, Error, SafetyFunction, SafetyValue, Smoothness,
};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use parry2d_f64::query::PointQuery as _;
use parry3d_f64::query::PointQuery as _;
use std::collections::HashMap;

/// Distances below this are treated as "on the surface", where the projection gives no direction
/// and the gradient is taken by central differences instead.
const ON_SURFACE: f64 = 1e-12;
/// Step of the central differences used on the surface.
const SURFACE_STEP: f64 = 1e-7;

/// Signed distance and its gradient from a projection `p` of `x` and the inside flag.
#[inline]
fn from_projection<const N: usize>(
    x: &SVector<f64, N>,
    p: &SVector<f64, N>,
    inside: bool,
    value_at: impl Fn(&SVector<f64, N>) -> f64,
) -> SafetyValue<N> {
    let d = x - p;
    let dist = d.norm();
    if dist > ON_SURFACE {
        let sign = if inside { -1.0 } else { 1.0 };
        return SafetyValue {
            value: sign * dist,
            gradient: sign * d / dist,
        };
    }
    // On the surface h = 0 and its gradient is the outward normal: central differences of the
    // signed distance, which is linear across the surface, recover it.
    let mut gradient = SVector::<f64, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = SURFACE_STEP;
        gradient[i] = (value_at(&(x + e)) - value_at(&(x - e))) / (2.0 * SURFACE_STEP);
    }
    SafetyValue {
        value: 0.0,
        gradient,
    }
}

/// The signed distance from a projection: -||x - p|| inside, +||x - p|| outside.
#[inline]
fn signed_distance<const N: usize>(x: &SVector<f64, N>, p: &SVector<f64, N>, inside: bool) -> f64 {
    let dist = (x - p).norm();
    if inside {
        -dist
    } else {
        dist
    }
}

fn to_glam2(x: &Vector2<f64>) -> parry2d_f64::math::Vector {
    (*x).into()
}
fn from_glam2(x: parry2d_f64::math::Vector) -> Vector2<f64> {
    x.into()
}
fn to_glam3(x: &Vector3<f64>) -> parry3d_f64::math::Vector {
    (*x).into()
}
fn from_glam3(x: parry3d_f64::math::Vector) -> Vector3<f64> {
    x.into()
}

fn check_all_finite<const N: usize>(
    what: &'static str,
    pts: &[SVector<f64, N>],
) -> Result<(), Error> {
    pts.iter().try_for_each(|p| check_finite(what, p))
}

/// A 2-D convex polygon: the convex hull of the given points.
#[derive(Clone, Debug)]
pub struct ConvexPolygon {
    shape: parry2d_f64::shape::ConvexPolygon,
}

impl ConvexPolygon {
    /// The convex hull of `points` (at least 3, not all collinear).
    pub fn new(points: &[Vector2<f64>]) -> Result<Self, Error> {
        if points.len() < 3 {
            return Err(Error::TooFew {
                what: "convex polygon",
                items: "points",
                needed: 3,
                found: points.len(),
            });
        }
        check_all_finite("convex polygon point", points)?;
        let pts: Vec<_> = points.iter().map(to_glam2).collect();
        let shape =
            parry2d_f64::shape::ConvexPolygon::from_convex_hull(&pts).ok_or(Error::Degenerate {
                what: "convex polygon",
                reason: "points are collinear",
            })?;
        if shape.points().len() < 3 {
            return Err(Error::Degenerate {
                what: "convex polygon",
                reason: "points are collinear",
            });
        }
        Ok(Self { shape })
    }

    /// The hull's vertices, counter-clockwise.
    pub fn vertices(&self) -> Vec<Vector2<f64>> {
        self.shape.points().iter().map(|p| from_glam2(*p)).collect()
    }
}

impl SafetyFunction<2> for ConvexPolygon {
    fn evaluate(&self, x: &Vector2<f64>) -> SafetyValue<2> {
        let proj = self.shape.project_local_point(to_glam2(x), false);
        from_projection(x, &from_glam2(proj.point), proj.is_inside, |y| {
            self.value(y)
        })
    }
    fn value(&self, x: &Vector2<f64>) -> f64 {
        let proj = self.shape.project_local_point(to_glam2(x), false);
        signed_distance(x, &from_glam2(proj.point), proj.is_inside)
    }
    /// The distance to a convex set is smooth outside it (docs/math.md, "Minimum search").
    fn smoothness_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> Option<Smoothness> {
        convex_exterior(self.lower_bound_on_ball(centre, radius))
    }
}

/// A 3-D convex polyhedron: the convex hull of the given points.
#[derive(Clone, Debug)]
pub struct ConvexPolyhedron {
    shape: parry3d_f64::shape::ConvexPolyhedron,
}

impl ConvexPolyhedron {
    /// The convex hull of `points` (at least 4, not all coplanar).
    pub fn new(points: &[Vector3<f64>]) -> Result<Self, Error> {
        if points.len() < 4 {
            return Err(Error::TooFew {
                what: "convex polyhedron",
                items: "points",
                needed: 4,
                found: points.len(),
            });
        }
        check_all_finite("convex polyhedron point", points)?;
        if !spans_three_dimensions(points) {
            return Err(Error::Degenerate {
                what: "convex polyhedron",
                reason: "points are coplanar",
            });
        }
        let pts: Vec<_> = points.iter().map(to_glam3).collect();
        let shape = parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&pts).ok_or(
            Error::Degenerate {
                what: "convex polyhedron",
                reason: "points are coplanar",
            },
        )?;
        Ok(Self { shape })
    }
}

/// Whether the points' scatter has a third principal axis of non-negligible size.
fn spans_three_dimensions(points: &[Vector3<f64>]) -> bool {
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let scatter = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>();
    let eig = scatter.symmetric_eigenvalues();
    eig.min() > 1e-12 * eig.max().max(f64::MIN_POSITIVE)
}

impl SafetyFunction<3> for ConvexPolyhedron {
    fn evaluate(&self, x: &Vector3<f64>) -> SafetyValue<3> {
        let proj = self.shape.project_local_point(to_glam3(x), false);
        from_projection(x, &from_glam3(proj.point), proj.is_inside, |y| {
            self.value(y)
        })
    }
    fn value(&self, x: &Vector3<f64>) -> f64 {
        let proj = self.shape.project_local_point(to_glam3(x), false);
        signed_distance(x, &from_glam3(proj.point), proj.is_inside)
    }
    /// The distance to a convex set is smooth outside it (docs/math.md, "Minimum search").
    fn smoothness_on_ball(&self, centre: &SVector<f64, 3>, radius: f64) -> Option<Smoothness> {
        convex_exterior(self.lower_bound_on_ball(centre, radius))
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
    /// reflection is accepted).
    pub fn new(
        centre: SVector<f64, N>,
        half_extents: SVector<f64, N>,
        rotation: SMatrix<f64, N, N>,
    ) -> Result<Self, Error> {
        check_finite("cuboid centre", &centre)?;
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
        let local = self.rotation.transpose() * (x - self.centre);
        let q = local.abs() - self.half_extents;
        let outside = q.map(|v| v.max(0.0));
        let out_norm = outside.norm();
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
    }
    /// The distance to a convex set is smooth outside it (docs/math.md, "Minimum search").
    fn smoothness_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Smoothness> {
        convex_exterior(self.lower_bound_on_ball(centre, radius))
    }
}

/// A capsule in any dimension: the points within `radius` of the segment from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule<const N: usize> {
    a: SVector<f64, N>,
    b: SVector<f64, N>,
    radius: f64,
}

impl<const N: usize> Capsule<N> {
    /// A capsule around the segment a-b (a may equal b: a ball).
    pub fn new(a: SVector<f64, N>, b: SVector<f64, N>, radius: f64) -> Result<Self, Error> {
        check_finite("capsule end point", &a)?;
        check_finite("capsule end point", &b)?;
        check_positive("capsule radius", radius)?;
        Ok(Self { a, b, radius })
    }
}

impl<const N: usize> SafetyFunction<N> for Capsule<N> {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        let ab = self.b - self.a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 {
            ((x - self.a).dot(&ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = x - (self.a + t * ab);
        let dist = d.norm();
        SafetyValue {
            value: dist - self.radius,
            gradient: if dist > 0.0 {
                d / dist
            } else {
                SVector::zeros()
            },
        }
    }

    /// h + radius is the distance to the segment (a convex set), smooth away from it, inside the
    /// capsule as outside.
    fn smoothness_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Smoothness> {
        convex_exterior(self.value(centre) + self.radius - radius)
    }
}

/// A 2-D non-convex obstacle given by its boundary: a closed, simple, counter-clockwise polygon.
///
/// Backed by a parry `Polyline` with the `ORIENTED` flag, whose inside test uses pseudo-normals and
/// is exact; parry's 2-D `TriMesh` was measured to give wrong distances inside (up to 0.43), so it is
/// not used.
#[derive(Clone, Debug)]
pub struct Outline {
    shape: parry2d_f64::shape::Polyline,
}

impl Outline {
    /// The polygon through `vertices` in counter-clockwise order (the last joins the first).
    pub fn new(vertices: &[Vector2<f64>]) -> Result<Self, Error> {
        let n = vertices.len();
        if n < 3 {
            return Err(Error::TooFew {
                what: "outline",
                items: "vertices",
                needed: 3,
                found: n,
            });
        }
        check_all_finite("outline vertex", vertices)?;
        let area2: f64 = (0..n)
            .map(|i| {
                let (p, q) = (vertices[i], vertices[(i + 1) % n]);
                p.x * q.y - q.x * p.y
            })
            .sum();
        if area2 <= 0.0 {
            return Err(Error::BadWinding {
                reason: "signed area is not positive (clockwise or degenerate)",
            });
        }
        if self_intersects(vertices) {
            return Err(Error::BadWinding {
                reason: "edges cross or touch",
            });
        }
        let pts: Vec<_> = vertices.iter().map(to_glam2).collect();
        let indices: Vec<[u32; 2]> = (0..n as u32).map(|i| [i, (i + 1) % n as u32]).collect();
        let shape = parry2d_f64::shape::Polyline::with_flags(
            pts,
            Some(indices),
            parry2d_f64::shape::PolylineFlags::ORIENTED,
        );
        Ok(Self { shape })
    }
}

/// Whether two non-adjacent edges of the closed polygon intersect (O(n^2), at construction only).
fn self_intersects(v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).perp(&(b - o));
    let seg_hit = |p1: Vector2<f64>, p2: Vector2<f64>, q1: Vector2<f64>, q2: Vector2<f64>| {
        let d1 = cross(q1, q2, p1);
        let d2 = cross(q1, q2, p2);
        let d3 = cross(p1, p2, q1);
        let d4 = cross(p1, p2, q2);
        d1 * d2 <= 0.0 && d3 * d4 <= 0.0
    };
    for i in 0..n {
        for j in (i + 1)..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            if seg_hit(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

impl SafetyFunction<2> for Outline {
    fn evaluate(&self, x: &Vector2<f64>) -> SafetyValue<2> {
        let proj = self.shape.project_local_point(to_glam2(x), false);
        from_projection(x, &from_glam2(proj.point), proj.is_inside, |y| {
            self.value(y)
        })
    }
    fn value(&self, x: &Vector2<f64>) -> f64 {
        let proj = self.shape.project_local_point(to_glam2(x), false);
        signed_distance(x, &from_glam2(proj.point), proj.is_inside)
    }
}

/// A 3-D obstacle given by a closed triangle mesh with outward (counter-clockwise seen from
/// outside) triangles; parry's `TriMesh` with the `ORIENTED` flag answers inside/outside by
/// pseudo-normals.
#[derive(Clone, Debug)]
pub struct OrientedMesh {
    shape: parry3d_f64::shape::TriMesh,
}

impl OrientedMesh {
    /// A mesh from vertices and triangles; it must be closed (every edge shared by exactly two
    /// triangles, in opposite directions) and enclose a positive volume.
    pub fn new(vertices: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Result<Self, Error> {
        if triangles.len() < 4 {
            return Err(Error::TooFew {
                what: "oriented mesh",
                items: "triangles",
                needed: 4,
                found: triangles.len(),
            });
        }
        check_all_finite("mesh vertex", vertices)?;
        for t in triangles {
            for &i in t {
                if i as usize >= vertices.len() {
                    return Err(Error::IndexOutOfRange {
                        index: i,
                        vertices: vertices.len(),
                    });
                }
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
        let volume6: f64 = triangles
            .iter()
            .map(|t| {
                let (p, q, r) = (
                    vertices[t[0] as usize],
                    vertices[t[1] as usize],
                    vertices[t[2] as usize],
                );
                p.dot(&q.cross(&r))
            })
            .sum();
        if volume6 <= 0.0 {
            return Err(Error::OpenMesh {
                reason: "enclosed volume is not positive: triangles face inwards".into(),
            });
        }
        let pts: Vec<_> = vertices.iter().map(to_glam3).collect();
        let shape = parry3d_f64::shape::TriMesh::with_flags(
            pts,
            triangles.to_vec(),
            parry3d_f64::shape::TriMeshFlags::ORIENTED,
        )
        .map_err(|e| Error::OpenMesh {
            reason: e.to_string(),
        })?;
        Ok(Self { shape })
    }
}

impl SafetyFunction<3> for OrientedMesh {
    fn evaluate(&self, x: &Vector3<f64>) -> SafetyValue<3> {
        let proj = self.shape.project_local_point(to_glam3(x), false);
        from_projection(x, &from_glam3(proj.point), proj.is_inside, |y| {
            self.value(y)
        })
    }
    fn value(&self, x: &Vector3<f64>) -> f64 {
        let proj = self.shape.project_local_point(to_glam3(x), false);
        signed_distance(x, &from_glam3(proj.point), proj.is_inside)
    }
}
