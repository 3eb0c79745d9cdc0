//! Bad input never panics and never reads as safe (docs/math.md, "Non-finite values").
//!
//! First a table of every defect found, each reproduced and now required to hold, then property
//! tests that throw random finite, huge (up to 1e300), tiny, NaN and infinite states and
//! constructor inputs at every shape and combinator. Evaluation must answer NaN at a non-finite
//! state, and at a finite state either NaN or the signed distance of an independent computation
//! (brute force with `f64::hypot`, a closed form, or the same shape at another power-of-two
//! scale); constructors must answer a shape or a typed error.

use geometry::{
    Ball, Capsule, ConvexPolygon, ConvexPolyhedron, Cuboid, Error, Flower, Inflated,
    ModulationGeometry, OrientedMesh, Outline, SafetyFunction, SafetyValue, SmoothUnion, StarShape,
    Union, MAX_COORDINATE, MAX_HULL_POINTS, MAX_MESH_TRIANGLES, MAX_OUTLINE_VERTICES,
};
use nalgebra::{Matrix2, Matrix3, Rotation3, SVector, Vector2, Vector3};
use proptest::prelude::*;

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

// ---------------------------------------------------------------------------------------------
// Independent references.

/// ||v|| by repeated `f64::hypot` (no overflow, no underflow).
fn hypot_norm<const N: usize>(v: &SVector<f64, N>) -> f64 {
    v.iter().fold(0.0, |acc, c| acc.hypot(*c))
}

/// Brute-force signed distance to a closed polygon: nearest edge with hypot lengths, sign by the
/// crossing number. Exact to rounding for coordinates up to 1e300.
fn polygon_sdf(v: &[Vector2<f64>], x: &Vector2<f64>) -> f64 {
    let n = v.len();
    let mut best = INF;
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        let ab = b - a;
        let length = hypot_norm(&ab);
        let u = ab / length;
        let t = (x - a).dot(&u).clamp(0.0, length);
        best = best.min(hypot_norm(&(x - (a + u * t))));
        if (a.y > x.y) != (b.y > x.y) && x.x < a.x + (x.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

/// Closed-form signed distance to an oriented box, with hypot lengths.
fn box_sdf<const N: usize>(
    centre: &SVector<f64, N>,
    half: &SVector<f64, N>,
    rotation: &nalgebra::SMatrix<f64, N, N>,
    x: &SVector<f64, N>,
) -> f64 {
    let q = (rotation.transpose() * (x - centre)).abs() - half;
    let outside = hypot_norm(&q.map(|c| c.max(0.0)));
    if outside > 0.0 {
        outside
    } else {
        q.max()
    }
}

/// The eight corners of a box and the twelve outward triangles of its surface.
fn box_mesh(
    centre: &Vector3<f64>,
    half: &Vector3<f64>,
    rotation: &Matrix3<f64>,
) -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let corners = (0..8u32)
        .map(|i| {
            let s = |bit: u32, h: f64| if i & bit != 0 { h } else { -h };
            centre + rotation * Vector3::new(s(1, half.x), s(2, half.y), s(4, half.z))
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    (corners, t)
}

/// A unit square and an L-shaped outline, counter-clockwise.
fn unit_square() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(0.0, 1.0),
    ]
}
fn l_shape() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(0.0, 0.0),
        Vector2::new(2.0, 0.0),
        Vector2::new(2.0, 1.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(1.0, 2.0),
        Vector2::new(0.0, 2.0),
    ]
}

/// The L-shaped prism L x [0, 1] as a closed outward mesh, and its exact signed distance (the
/// extrusion of the polygon's).
fn l_prism() -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let l = l_shape();
    let n = l.len() as u32;
    let mut v: Vec<Vector3<f64>> = l.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
    v.extend(l.iter().map(|p| Vector3::new(p.x, p.y, 1.0)));
    let mut t = Vec::new();
    // Caps: a fan from vertex 0 covers the L; bottom faces down, top faces up.
    for i in 1..n - 1 {
        t.push([0, i + 1, i]);
        t.push([n, n + i, n + i + 1]);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        t.push([i, j, n + j]);
        t.push([i, n + j, n + i]);
    }
    (v, t)
}
fn l_prism_sdf(x: &Vector3<f64>) -> f64 {
    let d2 = polygon_sdf(&l_shape(), &x.xy());
    let dz = (x.z - 0.5).abs() - 0.5;
    let outside = Vector2::new(d2.max(0.0), dz.max(0.0));
    hypot_norm(&outside) + d2.max(dz).min(0.0)
}

// ---------------------------------------------------------------------------------------------
// The contract.

/// Non-finite state: NaN value and gradient from both entry points.
fn nan_at<const N: usize>(h: &impl SafetyFunction<N>, x: &SVector<f64, N>) -> Result<(), String> {
    let s = h.evaluate(x);
    let v = h.value(x);
    if s.value.is_nan() && s.gradient.iter().all(|g| g.is_nan()) && v.is_nan() {
        Ok(())
    } else {
        Err(format!("at {x:?}: evaluate {s:?}, value {v}, not NaN"))
    }
}

/// What evaluation at a state must satisfy: NaN at a non-finite state; at a finite one a finite
/// value and gradient (value() agreeing with evaluate()) or NaN for both; and, where `reference`
/// is finite, agreement with it to `tolerance` (a NaN answer is then also accepted only if
/// `allow_nan`). Returns the answer.
fn contract<const N: usize>(
    h: &impl SafetyFunction<N>,
    x: &SVector<f64, N>,
    reference: f64,
    tolerance: f64,
    allow_nan: bool,
) -> Result<SafetyValue<N>, TestCaseError> {
    let s = h.evaluate(x);
    let v = h.value(x);
    if !x.iter().all(|c| c.is_finite()) {
        prop_assert!(s.value.is_nan() && s.gradient.iter().all(|g| g.is_nan()) && v.is_nan());
        return Ok(s);
    }
    if s.value.is_nan() {
        prop_assert!(
            s.gradient.iter().all(|g| g.is_nan()),
            "half-NaN {s:?} at {x:?}"
        );
        prop_assert!(v.is_nan(), "value {v} but evaluate NaN at {x:?}");
        prop_assert!(
            allow_nan || !reference.is_finite(),
            "NaN at {x:?}, reference {reference}"
        );
        return Ok(s);
    }
    prop_assert!(s.value.is_finite() && s.gradient.iter().all(|g| g.is_finite()));
    prop_assert_eq!(s.value, v, "value() and evaluate() disagree at {:?}", x);
    if reference.is_finite() {
        prop_assert!(
            (s.value - reference).abs() <= tolerance,
            "h = {} at {:?}, reference {} (tolerance {:e})",
            s.value,
            x,
            reference,
            tolerance
        );
    }
    Ok(s)
}

/// A ball bound must be NaN for an improper ball and otherwise not above h at points of the ball.
fn bound_holds<const N: usize>(
    h: &impl SafetyFunction<N>,
    centre: &SVector<f64, N>,
    radius: f64,
    tolerance: f64,
) -> Result<(), TestCaseError> {
    let bound = h.lower_bound_on_ball(centre, radius);
    let curvature = h.curvature_on_ball(centre, radius);
    let proper = centre.iter().all(|c| c.is_finite()) && radius.is_finite() && radius >= 0.0;
    if !proper {
        prop_assert!(
            bound.is_nan(),
            "bound {bound} for ball {centre:?}, {radius}"
        );
        prop_assert!(curvature.is_none());
        return Ok(());
    }
    prop_assert!(bound.is_nan() || bound.is_finite());
    if let Some(s) = curvature {
        prop_assert!(s.gradient.is_finite() && s.concavity.is_finite());
    }
    if bound.is_nan() {
        return Ok(());
    }
    for k in 0..=2 * N {
        // The centre and the 2N points at the radius along the axes.
        let mut y = *centre;
        if k > 0 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            y[(k - 1) / 2] += sign * radius;
        }
        let hy = h.value(&y);
        if hy.is_finite() {
            prop_assert!(
                hy >= bound - tolerance,
                "h({y:?}) = {hy} below the ball bound {bound}"
            );
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The table of defects found (issue 11), each reproduced and now required.

type Check = Box<dyn Fn() -> Result<(), String>>;

fn is_err<T>(r: Result<T, Error>, want: fn(&Error) -> bool) -> Result<(), String> {
    match r {
        Err(e) if want(&e) => Ok(()),
        Err(e) => Err(format!("wrong error: {e:?}")),
        Ok(_) => Err("accepted".into()),
    }
}
fn near(got: f64, want: f64, relative: f64) -> Result<(), String> {
    if (got - want).abs() <= relative * want.abs() {
        Ok(())
    } else {
        Err(format!("h = {got}, want {want}"))
    }
}
fn nan_value(got: f64) -> Result<(), String> {
    if got.is_nan() {
        Ok(())
    } else {
        Err(format!("{got} instead of NaN"))
    }
}

fn square() -> ConvexPolygon {
    ConvexPolygon::new(&unit_square()).unwrap()
}
fn cube() -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    box_mesh(
        &Vector3::zeros(),
        &Vector3::repeat(0.5),
        &Matrix3::identity(),
    )
}
fn flower_star() -> StarShape {
    StarShape::flower(
        Vector2::zeros(),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.0,
        },
    )
    .unwrap()
}

/// A member written elsewhere that breaks the contract: NaN value at every state, NaN
/// curvature bounds, and -inf ball bounds.
struct Broken;
impl SafetyFunction<2> for Broken {
    fn evaluate(&self, _: &Vector2<f64>) -> SafetyValue<2> {
        SafetyValue {
            value: NAN,
            gradient: Vector2::zeros(),
        }
    }
    fn lower_bound_on_ball(&self, _: &Vector2<f64>, _: f64) -> f64 {
        -INF
    }
    fn curvature_on_ball(&self, _: &Vector2<f64>, _: f64) -> Option<geometry::Curvature> {
        Some(geometry::Curvature {
            gradient: NAN,
            concavity: NAN,
        })
    }
}

fn cases() -> Vec<(&'static str, Check)> {
    let nan2 = Vector2::new(NAN, 0.5);
    let nan3 = Vector3::new(NAN, 0.5, 0.0);
    vec![
        // 1. parry-backed shapes returned h = 0 at a NaN state.
        (
            "convex polygon at NaN",
            Box::new(move || nan_at(&square(), &nan2)),
        ),
        (
            "outline at NaN",
            Box::new(move || nan_at(&Outline::new(&l_shape()).unwrap(), &nan2)),
        ),
        (
            "outline at +inf",
            Box::new(|| nan_at(&Outline::new(&l_shape()).unwrap(), &Vector2::new(INF, 0.5))),
        ),
        (
            "convex polyhedron at NaN",
            Box::new(move || nan_at(&ConvexPolyhedron::new(&cube().0).unwrap(), &nan3)),
        ),
        (
            "mesh at NaN",
            Box::new(move || {
                let (v, t) = cube();
                nan_at(&OrientedMesh::new(&v, &t).unwrap(), &nan3)
            }),
        ),
        (
            "mesh at -inf",
            Box::new(|| {
                let (v, t) = cube();
                nan_at(
                    &OrientedMesh::new(&v, &t).unwrap(),
                    &Vector3::new(0.0, -INF, 0.0),
                )
            }),
        ),
        // 2. Union::value(NaN) was +inf (f64::min drops NaN); evaluate dropped NaN members too.
        (
            "union at NaN",
            Box::new(move || {
                let b = Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap();
                nan_at(&Union::new(vec![b, b]).unwrap(), &nan2)
            }),
        ),
        (
            "smooth union at NaN",
            Box::new(move || {
                let b = Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap();
                nan_at(&SmoothUnion::new(vec![b, b], 10.0).unwrap(), &nan2)
            }),
        ),
        (
            "inflation at NaN",
            Box::new(move || nan_at(&Inflated::new(square(), 0.1).unwrap(), &nan2)),
        ),
        (
            "a union with a member that overflows is NaN (it was +inf: safe)",
            Box::new(|| {
                // x - c = 1.8e308 + 1e300 overflows for the first ball only.
                let far = Ball::new(Vector2::new(-MAX_COORDINATE, 0.0), 1.0).unwrap();
                let near = Ball::new(Vector2::new(MAX_COORDINATE, 0.0), 1.0).unwrap();
                let x = Vector2::new(f64::MAX, 0.0);
                nan_value(far.value(&x))?;
                let union = Union::new(vec![far, near]).unwrap();
                nan_value(union.value(&x))?;
                nan_value(union.evaluate(&x).value)?;
                nan_value(
                    SmoothUnion::new(vec![far, near], 1.0)
                        .unwrap()
                        .evaluate(&x)
                        .value,
                )
            }),
        ),
        (
            "combinators keep a broken member's NaN (f64::min and f64::max drop it)",
            Box::new(|| {
                let ball = || Box::new(Ball::new(Vector2::zeros(), 1.0).unwrap());
                let members = || -> Vec<Box<dyn SafetyFunction<2>>> { vec![ball(), Box::new(Broken)] };
                let x = Vector2::new(3.0, 0.0);
                let union = Union::new(members()).unwrap();
                nan_value(union.value(&x))?;
                nan_value(union.evaluate(&x).value)?;
                nan_value(union.lower_bound_on_ball(&x, 0.1))?;
                let smooth = SmoothUnion::new(members(), 10.0).unwrap();
                nan_value(smooth.evaluate(&x).value)?;
                nan_value(smooth.lower_bound_on_ball(&x, 0.1))?;
                let inflated = Inflated::new(Broken, 0.1).unwrap();
                nan_value(inflated.value(&x))?;
                nan_value(inflated.lower_bound_on_ball(&x, 0.1))?;
                let bounds = [
                    union.curvature_on_ball(&x, 0.1),
                    smooth.curvature_on_ball(&x, 0.1),
                    inflated.curvature_on_ball(&x, 0.1),
                ];
                if let Some(s) = bounds.iter().flatten().next() {
                    return Err(format!("curvature {s:?} from a NaN bound"));
                }
                Ok(())
            }),
        ),
        (
            "a cuboid at a state whose offset overflows is NaN",
            Box::new(|| {
                let rotation = Matrix2::new(0.0, -1.0, 1.0, 0.0);
                let c = Cuboid::new(Vector2::new(-MAX_COORDINATE, 0.0), Vector2::repeat(1.0), rotation);
                nan_value(c.unwrap().value(&Vector2::new(f64::MAX, 0.0)))
            }),
        ),
        (
            "union bounds of improper balls are NaN (a NaN radius gave +inf)",
            Box::new(move || {
                let b = Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap();
                let u = Union::new(vec![b, b]).unwrap();
                nan_value(u.lower_bound_on_ball(&nan2, 0.1))?;
                nan_value(u.lower_bound_on_ball(&Vector2::zeros(), NAN))?;
                nan_value(u.lower_bound_on_ball(&Vector2::zeros(), -1.0))?;
                nan_value(u.lower_bound_on_ball(&Vector2::zeros(), INF))
            }),
        ),
        // 3. Far away and huge: -inf inside, 0, NaN, and an overflowing validation.
        (
            "unit square at (1e155, 0.5) is 1e155 away, outside",
            Box::new(|| near(square().value(&Vector2::new(1e155, 0.5)), 1e155, 1e-15)),
        ),
        (
            "unit square at (1e300, 1e300)",
            Box::new(|| {
                let x = Vector2::new(1e300, 1e300);
                near(square().value(&x), polygon_sdf(&unit_square(), &x), 1e-15)
            }),
        ),
        (
            "outline at (1e200, 0.5)",
            Box::new(|| {
                near(
                    Outline::new(&l_shape())
                        .unwrap()
                        .value(&Vector2::new(1e200, 0.5)),
                    1e200,
                    1e-15,
                )
            }),
        ),
        (
            "outline at 1e17 (-0.2, 1): parry's inside test lost its sign",
            Box::new(|| {
                let x = Vector2::new(-0.2, 1.0) * 1e17;
                let got = Outline::new(&l_shape()).unwrap().value(&x);
                near(got, polygon_sdf(&l_shape(), &x), 1e-15)
            }),
        ),
        (
            "mesh at (1e100, 0.5, 0)",
            Box::new(|| {
                let (v, t) = cube();
                let x = Vector3::new(1e100, 0.5, 0.0);
                near(OrientedMesh::new(&v, &t).unwrap().value(&x), 1e100, 1e-15)
            }),
        ),
        (
            "mesh at 1e16 (1, 0.3, 0.1): parry's inside test lost its sign",
            Box::new(|| {
                let (v, t) = cube();
                let x = Vector3::new(1.0, 0.3, 0.1) * 1e16;
                let want = box_sdf(
                    &Vector3::zeros(),
                    &Vector3::repeat(0.5),
                    &Matrix3::identity(),
                    &x,
                );
                near(OrientedMesh::new(&v, &t).unwrap().value(&x), want, 1e-15)
            }),
        ),
        (
            "polyhedron at (1e200, 0.5, 0)",
            Box::new(|| {
                let x = Vector3::new(1e200, 0.5, 0.0);
                near(
                    ConvexPolyhedron::new(&cube().0).unwrap().value(&x),
                    1e200,
                    1e-15,
                )
            }),
        ),
        (
            "capsule longer than 1e154",
            Box::new(|| {
                let c =
                    Capsule::new(Vector2::new(-1e155, 0.0), Vector2::new(1e155, 0.0), 1.0).unwrap();
                near(c.value(&Vector2::new(0.0, 3.0)), 2.0, 1e-15)?;
                near(
                    c.value(&Vector2::new(3e155, 4e155)),
                    hypot_norm(&Vector2::new(2e155, 4e155)),
                    1e-15,
                )
            }),
        ),
        (
            "ball and star at (1e300, 1e300)",
            Box::new(|| {
                let x = Vector2::new(1e300, 1e300);
                let b = Ball::new(Vector2::zeros(), 1.0).unwrap();
                near(b.value(&x), hypot_norm(&x), 1e-15)?;
                near(flower_star().value(&x), hypot_norm(&x), 1e-15)
            }),
        ),
        (
            "crossing outline scaled by 1e160 is rejected",
            Box::new(|| {
                let bowtie = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.5)]
                    .map(|(a, b)| Vector2::new(a, b) * 1e160);
                is_err(Outline::new(&bowtie), |e| {
                    matches!(e, Error::BadWinding { .. })
                })
            }),
        ),
        (
            "an inward mesh at 1e103 is rejected (its volume overflowed to NaN and passed)",
            Box::new(|| {
                let (v, t) = box_mesh(
                    &Vector3::new(1e103, -1e103, 1e103),
                    &Vector3::repeat(1e102),
                    &Matrix3::identity(),
                );
                let flipped: Vec<[u32; 3]> = t.iter().map(|f| [f[0], f[2], f[1]]).collect();
                is_err(OrientedMesh::new(&v, &flipped), |e| {
                    matches!(e, Error::OpenMesh { .. })
                })
            }),
        ),
        (
            "coordinates beyond MAX_COORDINATE",
            Box::new(|| {
                is_err(
                    Ball::new(Vector2::new(1e301, 0.0), 1.0),
                    |e| matches!(e, Error::TooLarge { value, .. } if *value == 1e301),
                )?;
                is_err(
                    Capsule::new(Vector2::zeros(), Vector2::zeros(), 1e305),
                    |e| matches!(e, Error::TooLarge { .. }),
                )?;
                let big = unit_square().iter().map(|p| p * 1e301).collect::<Vec<_>>();
                is_err(Outline::new(&big), |e| matches!(e, Error::TooLarge { .. }))
            }),
        ),
        (
            "a tiny polygon (1e-300) is exact (parry's hull panicked, the outline's area underflowed)",
            Box::new(|| {
                let tiny: Vec<_> = unit_square().iter().map(|p| p * 1e-300).collect();
                let p = ConvexPolygon::new(&tiny).unwrap();
                let x = Vector2::new(3e-300, 0.5e-300);
                near(p.value(&x), 2e-300, 1e-14)?;
                near(Outline::new(&tiny).unwrap().value(&x), 2e-300, 1e-14)
            }),
        ),
        (
            "a polygon spanning a subnormal extent is rejected",
            Box::new(|| {
                let sub: Vec<_> = unit_square().iter().map(|p| p * 1e-310).collect();
                is_err(ConvexPolygon::new(&sub), |e| {
                    matches!(e, Error::TooSmall { .. })
                })
            }),
        ),
        (
            "a smooth union of sharpness 1e300 on a polygon's surface is finite (it was +inf)",
            Box::new(|| {
                // value() and evaluate() used to disagree by 1e-13 here, which made the weights 0.
                let s = SmoothUnion::new(vec![square()], 1e300).unwrap();
                let x = Vector2::new(0.5, 1e-13);
                near(s.evaluate(&x).value, -1e-13, 1e-9)
            }),
        ),
        (
            "a softmin sharpness below 1 / MAX_COORDINATE is rejected",
            Box::new(|| {
                is_err(SmoothUnion::new(vec![square()], 1e-301), |e| {
                    matches!(e, Error::TooSmall { .. })
                })
            }),
        ),
        // 4. Degenerate input parry's hulls panic on.
        (
            "convex polygon of three identical points",
            Box::new(|| {
                is_err(ConvexPolygon::new(&[Vector2::new(1.0, 1.0); 3]), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "convex polygon of collinear and repeated points",
            Box::new(|| {
                let pts = [(0.0, 0.0), (1.0, 1.0), (1.0, 1.0), (2.0, 2.0), (0.0, 0.0)]
                    .map(|(a, b)| Vector2::new(a, b));
                is_err(ConvexPolygon::new(&pts), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "a convex polygon keeps a nearly straight vertex (it was \"collinear\")",
            Box::new(|| {
                // parry's own hull drops vertices turning by less than 1.7e-4 rad (and then called
                // this triangle collinear).
                let pts = [(0.0, 0.0), (2.0, 0.0), (1.0, 1e-5)].map(|(a, b)| Vector2::new(a, b));
                let p = ConvexPolygon::new(&pts).unwrap();
                let x = Vector2::new(1.0, 2e-6);
                near(p.value(&x), polygon_sdf(&pts, &x), 1e-9)
            }),
        ),
        (
            "a 40000-gon is a polygon (it was \"collinear\")",
            Box::new(|| {
                let n = 40_000;
                let pts: Vec<_> = (0..n)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / n as f64;
                        Vector2::new(a.cos(), a.sin())
                    })
                    .collect();
                let p = ConvexPolygon::new(&pts).map_err(|e| e.to_string())?;
                near(p.value(&Vector2::zeros()), -1.0, 1e-8)
            }),
        ),
        (
            "convex polyhedron of one repeated point",
            Box::new(|| {
                is_err(ConvexPolyhedron::new(&[Vector3::repeat(2.0); 5]), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "convex polyhedron of collinear points",
            Box::new(|| {
                let pts: Vec<_> = (0..6).map(|i| Vector3::repeat(i as f64)).collect();
                is_err(ConvexPolyhedron::new(&pts), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "a slab parry's hull flattens is rejected (h was 2e-4 on its top face)",
            Box::new(|| {
                let (v, _) = box_mesh(
                    &Vector3::zeros(),
                    &Vector3::new(1.0, 1.0, 1e-4),
                    &Matrix3::identity(),
                );
                is_err(ConvexPolyhedron::new(&v), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "outline with a repeated vertex",
            Box::new(|| {
                let mut v = l_shape();
                v.insert(2, v[2]);
                is_err(Outline::new(&v), |e| matches!(e, Error::TooSmall { .. }))
            }),
        ),
        (
            "outline that folds back onto an edge",
            Box::new(|| {
                let v = [(0.0, 0.0), (2.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
                    .map(|(a, b)| Vector2::new(a, b));
                is_err(Outline::new(&v), |e| matches!(e, Error::BadWinding { .. }))
            }),
        ),
        (
            "an outline with collinear but disjoint edges is accepted (it was \"touching\")",
            Box::new(|| {
                // The old crossing test called collinear edges "touching" wherever they lay.
                let comb = [
                    (0.0, 0.0),
                    (1.0, 0.0),
                    (1.0, 1.0),
                    (2.0, 1.0),
                    (2.0, 0.0),
                    (3.0, 0.0),
                    (3.0, 2.0),
                    (0.0, 2.0),
                ]
                .map(|(a, b)| Vector2::new(a, b));
                let o = Outline::new(&comb).map_err(|e| e.to_string())?;
                let x = Vector2::new(1.5, 0.25);
                near(o.value(&x), polygon_sdf(&comb, &x), 1e-12)
            }),
        ),
        (
            "mesh with a triangle repeating a vertex",
            Box::new(|| {
                let (v, mut t) = cube();
                t[0] = [0, 0, 1];
                is_err(OrientedMesh::new(&v, &t), |e| {
                    matches!(e, Error::Degenerate { .. })
                })
            }),
        ),
        (
            "a mesh with a zero-area triangle is rejected",
            Box::new(|| {
                // A tetrahedron whose fourth vertex lies on an edge.
                let v = vec![
                    Vector3::zeros(),
                    Vector3::x(),
                    Vector3::y(),
                    Vector3::x() * 0.5,
                ];
                let t = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
                is_err(OrientedMesh::new(&v, &t), |e| {
                    matches!(e, Error::TooSmall { .. })
                })
            }),
        ),
        (
            "a mesh with a double-sided fin is rejected (points beside the fin read inside)",
            Box::new(|| {
                let (mut v, mut t) = cube();
                v.extend([
                    Vector3::new(2.0, 0.0, 0.0),
                    Vector3::new(3.0, 0.0, 0.0),
                    Vector3::new(2.0, 1.0, 0.0),
                ]);
                t.extend([[8, 9, 10], [8, 10, 9]]);
                is_err(OrientedMesh::new(&v, &t), |e| {
                    matches!(e, Error::OpenMesh { .. })
                })
            }),
        ),
        (
            "mesh index u32::MAX",
            Box::new(|| {
                let (v, mut t) = cube();
                t[3][1] = u32::MAX;
                is_err(OrientedMesh::new(&v, &t), |e| {
                    matches!(
                        e,
                        Error::IndexOutOfRange {
                            index: u32::MAX,
                            vertices: 8
                        }
                    )
                })
            }),
        ),
        (
            "unused far vertices of a mesh do not enter its frame",
            Box::new(|| {
                let (mut v, t) = cube();
                v.push(Vector3::repeat(1e300));
                let m = OrientedMesh::new(&v, &t).map_err(|e| e.to_string())?;
                near(m.value(&Vector3::new(2.0, 0.0, 0.0)), 1.5, 1e-12)
            }),
        ),
        // 5. Counts.
        (
            "star outline with usize::MAX vertices",
            Box::new(|| {
                is_err(flower_star().outline(usize::MAX), |e| {
                    matches!(
                        e,
                        Error::TooMany {
                            limit: MAX_OUTLINE_VERTICES,
                            found: usize::MAX,
                            ..
                        }
                    )
                })
            }),
        ),
        (
            "star outline with 2^33 vertices (137 GB)",
            Box::new(|| {
                is_err(flower_star().outline(1 << 33), |e| {
                    matches!(e, Error::TooMany { .. })
                })
            }),
        ),
        (
            "star outline with 2 vertices",
            Box::new(|| {
                is_err(flower_star().outline(2), |e| {
                    matches!(e, Error::TooFew { found: 2, .. })
                })
            }),
        ),
        (
            "outline, hull and mesh counts above their limits",
            Box::new(|| {
                let many = vec![Vector2::zeros(); MAX_OUTLINE_VERTICES + 1];
                is_err(Outline::new(&many), |e| matches!(e, Error::TooMany { .. }))?;
                let many = vec![Vector2::zeros(); MAX_HULL_POINTS + 1];
                is_err(ConvexPolygon::new(&many), |e| {
                    matches!(e, Error::TooMany { .. })
                })?;
                let many = vec![Vector3::zeros(); MAX_HULL_POINTS + 1];
                is_err(ConvexPolyhedron::new(&many), |e| {
                    matches!(e, Error::TooMany { .. })
                })?;
                let many = vec![[0, 1, 2]; MAX_MESH_TRIANGLES + 1];
                is_err(OrientedMesh::new(&cube().0, &many), |e| {
                    matches!(e, Error::TooMany { .. })
                })
            }),
        ),
        // 6. Modulation geometry.
        (
            "modulation at NaN and inf is NaN, never a direction",
            Box::new(|| {
                let b = Ball::new(Vector2::new(-0.6, 0.0), 0.3).unwrap();
                let star = flower_star();
                for x in [
                    Vector2::new(NAN, 0.0),
                    Vector2::new(INF, 0.0),
                    Vector2::new(0.0, -INF),
                ] {
                    nan_value(b.gamma(&x))?;
                    nan_value(star.gamma(&x))?;
                    for d in [
                        b.normal(&x),
                        b.reference_direction(&x),
                        star.normal(&x),
                        star.reference_direction(&x),
                    ] {
                        if !d.iter().all(|c| c.is_nan()) {
                            return Err(format!("direction {d:?} at {x:?}"));
                        }
                    }
                }
                Ok(())
            }),
        ),
        (
            "modulation at (1e300, 1e300) is finite and right",
            Box::new(|| {
                let b = Ball::new(Vector2::zeros(), 1.0).unwrap();
                let x = Vector2::new(1e300, 1e300);
                near(b.gamma(&x), hypot_norm(&x), 1e-15)?;
                let want = Vector2::repeat(std::f64::consts::FRAC_1_SQRT_2);
                if (b.normal(&x) - want).norm() > 1e-15
                    || (b.reference_direction(&x) + want).norm() > 1e-15
                {
                    return Err(format!(
                        "{:?} {:?}",
                        b.normal(&x),
                        b.reference_direction(&x)
                    ));
                }
                near(flower_star().gamma(&x), hypot_norm(&x), 1e-15)
            }),
        ),
    ]
}

#[test]
fn every_reproduced_defect_now_holds() {
    let failures: Vec<String> = cases()
        .into_iter()
        .filter_map(|(name, check)| check().err().map(|e| format!("{name}: {e}")))
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

// ---------------------------------------------------------------------------------------------
// Property tests.

/// A coordinate of any kind: ordinary, huge, tiny, zero, extreme, NaN or infinite.
fn coordinate() -> impl Strategy<Value = f64> {
    let sign = prop_oneof![Just(1.0), Just(-1.0)];
    prop_oneof![
        4 => -10.0..10.0f64,
        2 => (sign.clone(), 100.0..300.0f64).prop_map(|(s, e)| s * 10f64.powf(e)),
        2 => (sign, -300.0..-100.0f64).prop_map(|(s, e)| s * 10f64.powf(e)),
        1 => prop_oneof![
            Just(0.0),
            Just(NAN),
            Just(INF),
            Just(-INF),
            Just(f64::MAX),
            Just(-f64::MAX),
            Just(f64::MIN_POSITIVE),
            Just(5e-324),
            Just(MAX_COORDINATE),
        ],
    ]
}

fn state<const N: usize>() -> impl Strategy<Value = SVector<f64, N>> {
    proptest::collection::vec(coordinate(), N).prop_map(SVector::from_iterator)
}

/// A power of ten for a shape's size or position: ordinary, huge or tiny.
fn magnitude() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => -1.0..1.0f64,
        1 => 100.0..299.0f64,
        1 => -299.0..-100.0f64,
    ]
    .prop_map(|e| 10f64.powf(e))
}

/// A state at a random distance from a shape of size `size` around `centre`: near its surface,
/// inside, or up to 1e30 sizes away (or a wild state).
fn around<const N: usize>(
    centre: SVector<f64, N>,
    size: f64,
) -> impl Strategy<Value = SVector<f64, N>> {
    prop_oneof![
        3 => (proptest::collection::vec(-1.0..1.0f64, N), -3.0..30.0f64).prop_map(move |(u, e)| {
            centre + SVector::<f64, N>::from_iterator(u) * (size * 10f64.powf(e))
        }),
        3 => proptest::collection::vec(-2.0..2.0f64, N)
            .prop_map(move |u| centre + SVector::<f64, N>::from_iterator(u) * size),
        1 => state::<N>(),
    ]
}

/// Where a shape of size `size` lies: mostly within 1e7 sizes of the origin (resolvable in f64),
/// sometimes anywhere (then it may be lost in the rounding of its position).
fn position(size: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => (-3.0..7.0f64, prop_oneof![Just(1.0), Just(-1.0)])
            .prop_map(move |(e, s)| s * (size * 10f64.powf(e)).min(1e299)),
        1 => magnitude(),
    ]
}

/// Tolerance of a distance computed from coordinates of magnitude `scale`.
fn tolerance(scale: f64) -> f64 {
    1e-12 * scale
}

fn scale_of<const N: usize>(x: &SVector<f64, N>, shape: f64) -> f64 {
    x.amax().max(shape)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Random constructor inputs: a shape or a typed error, never a panic; and every shape built
    /// answers NaN or a finite value at any state.
    #[test]
    fn constructors_answer_shapes_or_errors(
        a in state::<2>(), b in state::<2>(), c in state::<2>(), d in state::<2>(),
        r in coordinate(), amp in coordinate(), lobes in any::<u32>(), x in state::<2>(),
        a3 in state::<3>(), b3 in state::<3>(), c3 in state::<3>(), d3 in state::<3>(), x3 in state::<3>(),
    ) {
        let shapes2: Vec<Box<dyn SafetyFunction<2>>> = [
            Ball::new(a, r).map(|s| Box::new(s) as Box<dyn SafetyFunction<2>>),
            Capsule::new(a, b, r).map(|s| Box::new(s) as _),
            Cuboid::axis_aligned(a, b).map(|s| Box::new(s) as _),
            Cuboid::new(a, b, Matrix2::new(c.x, c.y, d.x, d.y)).map(|s| Box::new(s) as _),
            ConvexPolygon::new(&[a, b, c, d]).map(|s| Box::new(s) as _),
            Outline::new(&[a, b, c, d]).map(|s| Box::new(s) as _),
            StarShape::flower(a, Flower { mean_radius: r, amplitude: amp, lobes, orientation: b.x })
                .map(|s| Box::new(s) as _),
            Inflated::new(Ball::new(Vector2::zeros(), 1.0).unwrap(), r).map(|s| Box::new(s) as _),
            SmoothUnion::new(vec![Ball::new(Vector2::zeros(), 1.0).unwrap()], r).map(|s| Box::new(s) as _),
        ]
        .into_iter()
        .filter_map(Result::ok)
        .collect();
        for h in &shapes2 {
            contract(h, &x, NAN, 0.0, true)?;
            // Distances are exact to rounding of the coordinates involved, the shape's included.
            let points = [a, b, c, d, x];
            let inputs = points.iter().flat_map(|v| v.iter().copied()).chain([r, amp]);
            let scale = inputs.filter(|v| v.is_finite()).fold(0.0, |m: f64, v| m.max(v.abs()));
            bound_holds(h, &x, r, tolerance(scale))?;
        }
        let shapes3: Vec<Box<dyn SafetyFunction<3>>> = [
            ConvexPolyhedron::new(&[a3, b3, c3, d3, x3]).map(|s| Box::new(s) as Box<dyn SafetyFunction<3>>),
            OrientedMesh::new(&[a3, b3, c3, d3], &[[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
                .map(|s| Box::new(s) as _),
            Cuboid::axis_aligned(a3, b3).map(|s| Box::new(s) as _),
            Capsule::new(a3, b3, r).map(|s| Box::new(s) as _),
        ]
        .into_iter()
        .filter_map(Result::ok)
        .collect();
        for h in &shapes3 {
            contract(h, &x3, NAN, 0.0, true)?;
        }
        if let Ok(star) = StarShape::flower(a, Flower { mean_radius: r, amplitude: amp, lobes, orientation: b.x }) {
            // Any vertex count: an outline or a typed error (an outline too fine for f64 is
            // rejected, not accepted with crossing edges).
            if let Ok(outline) = star.outline(lobes as usize % 512) {
                contract(&outline, &x, NAN, 0.0, true)?;
            }
        }
    }

    /// Convex polygons and outlines of random size and position against the brute force, at
    /// states near, inside, far and wild.
    #[test]
    fn polygons_match_the_brute_force(
        radii in proptest::collection::vec(0.3..1.0f64, 3..12),
        twist in 0.0..1.0f64,
        (size, position) in magnitude().prop_flat_map(|size| (Just(size), (position(size), -1.0..1.0f64, -1.0..1.0f64))),
        probe in around::<2>(Vector2::zeros(), 1.0),
    ) {
        let centre = Vector2::new(position.1, position.2) * position.0;
        let n = radii.len();
        // A star-shaped polygon (so simple) and its convex hull.
        let vertices: Vec<Vector2<f64>> = radii
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let a = std::f64::consts::TAU * (i as f64 + 0.5 * twist) / n as f64;
                centre + Vector2::new(a.cos(), a.sin()) * (r * size)
            })
            .collect();
        let y = centre + probe * size;
        let scale = scale_of(&y, centre.amax() + size);
        // Resolvable in f64: the shape is not lost in the rounding of its position.
        let resolvable = size >= 1e-8 * centre.amax();
        let outline = Outline::new(&vertices);
        let polygon = ConvexPolygon::new(&vertices);
        if !resolvable {
            for e in [outline.err(), polygon.err()].into_iter().flatten() {
                prop_assert!(matches!(e, Error::Degenerate { .. } | Error::TooSmall { .. } | Error::BadWinding { .. }), "{e:?}");
            }
            return Ok(());
        }
        let outline = outline.unwrap();
        contract(&outline, &y, polygon_sdf(&vertices, &y), tolerance(scale), false)?;
        contract(&outline, &probe, NAN, 0.0, true)?;
        bound_holds(&outline, &y, size * 0.1, tolerance(scale))?;
        let polygon = polygon.unwrap();
        let hull = polygon.vertices();
        contract(&polygon, &y, polygon_sdf(&hull, &y), tolerance(scale), false)?;
        bound_holds(&polygon, &y, size * 0.1, tolerance(scale))?;
    }

    /// Boxes of random size, position and rotation as closed-form cuboids, convex polyhedra of
    /// their corners and meshes of their faces: all three agree with the closed form.
    #[test]
    fn boxes_polyhedra_and_meshes_match_the_closed_form(
        angles in (0.0..6.3f64, 0.0..6.3f64, 0.0..6.3f64),
        half in (0.2..1.0f64, 0.2..1.0f64, 0.2..1.0f64),
        (size, position) in magnitude().prop_flat_map(|size| (Just(size), (position(size), -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64))),
        probe in around::<3>(Vector3::zeros(), 1.0),
    ) {
        let rotation = *Rotation3::from_euler_angles(angles.0, angles.1, angles.2).matrix();
        let half = Vector3::new(half.0, half.1, half.2) * size;
        let centre = Vector3::new(position.1, position.2, position.3) * position.0;
        let y = centre + probe * size;
        let reference = box_sdf(&centre, &half, &rotation, &y);
        let scale = scale_of(&y, centre.amax() + size);
        let (corners, triangles) = box_mesh(&centre, &half, &rotation);
        let cuboid = Cuboid::new(centre, half, rotation).unwrap();
        contract(&cuboid, &y, reference, tolerance(scale), false)?;
        if size < 1e-8 * centre.amax() {
            // The corners are lost in the rounding of the position: a typed error at most.
            if let Err(e) = ConvexPolyhedron::new(&corners) {
                prop_assert!(matches!(e, Error::Degenerate { .. } | Error::TooSmall { .. }), "{e:?}");
            }
            return Ok(());
        }
        let polyhedron = ConvexPolyhedron::new(&corners).unwrap();
        contract(&polyhedron, &y, reference, tolerance(scale), false)?;
        let mesh = OrientedMesh::new(&corners, &triangles).unwrap();
        contract(&mesh, &y, reference, tolerance(scale), false)?;
        contract(&mesh, &probe, NAN, 0.0, true)?;
        for h in [&cuboid as &dyn SafetyFunction<3>, &polyhedron, &mesh] {
            bound_holds(&h, &y, size * 0.1, tolerance(scale))?;
        }
    }

    /// A non-convex mesh (the L prism) at power-of-two scales against the extruded brute force.
    #[test]
    fn a_non_convex_mesh_matches_the_extrusion(
        k in prop_oneof![Just(0i32), -990..-300i32, 300..990i32],
        probe in around::<3>(Vector3::new(1.0, 1.0, 0.5), 1.0),
    ) {
        let s = 2f64.powi(k);
        let (v, t) = l_prism();
        let scaled: Vec<_> = v.iter().map(|p| p * s).collect();
        let mesh = OrientedMesh::new(&scaled, &t).unwrap();
        let y = probe * s;
        let reference = if probe.iter().all(|c| c.is_finite()) { l_prism_sdf(&probe) * s } else { NAN };
        contract(&mesh, &y, reference, tolerance(scale_of(&y, 2.0 * s)), false)?;
    }

    /// Balls, capsules and stars against closed forms with hypot, at any state.
    #[test]
    fn closed_forms_match(
        c in state::<2>(), b in state::<2>(), r in coordinate(), x in state::<2>(),
        size in magnitude(), probe in around::<2>(Vector2::zeros(), 1.0),
    ) {
        if let Ok(ball) = Ball::new(c, r) {
            // NaN only where the distance itself overflows.
            let reference = hypot_norm(&(x - c)) - r;
            contract(&ball, &x, reference, tolerance(scale_of(&x, c.amax() + r)), false)?;
            bound_holds(&ball, &x, r, tolerance(scale_of(&x, c.amax() + r)))?;
        }
        // A capsule of size `size` at c, probed around it.
        if c.iter().all(|v| v.is_finite() && v.abs() <= 1e299) {
            let (a, e) = (c, c + Vector2::new(0.8, -0.3) * size);
            let capsule = Capsule::new(a, e, 0.2 * size).unwrap();
            let y = c + probe * size;
            let ab = e - a;
            let length = hypot_norm(&ab);
            let u = ab / length;
            let t = (y - a).dot(&u).clamp(0.0, length);
            let reference = hypot_norm(&(y - (a + u * t))) - 0.2 * size;
            contract(&capsule, &y, reference, tolerance(scale_of(&y, c.amax() + size)), false)?;
            bound_holds(&capsule, &y, size, tolerance(scale_of(&y, c.amax() + size)))?;
            let _ = b;
        }
        let star = StarShape::flower(c, Flower { mean_radius: size, amplitude: 0.3 * size, lobes: 5, orientation: 0.3 });
        if let Ok(star) = star {
            let y = c + probe * size;
            let d = y - c;
            let (rho, phi) = (hypot_norm(&d), d.y.atan2(d.x));
            // NaN where grad h = e_rho - r'(phi) / rho e_phi overflows (next to the centre).
            let reference = if (star.profile().radius_derivative(phi) / rho).is_finite() || rho == 0.0 {
                rho - star.profile().radius(phi)
            } else {
                NAN
            };
            contract(&star, &y, reference, tolerance(scale_of(&y, c.amax() + size)), false)?;
            bound_holds(&star, &y, size * 0.1, tolerance(scale_of(&y, c.amax() + size)))?;
            prop_assert!(star.curvature_on_ball(&y, NAN).is_none());
        }
    }

    /// Unions, smooth unions and inflations propagate NaN and bound the members' minimum.
    #[test]
    fn combinators_follow_their_members(
        c1 in state::<2>(), c2 in state::<2>(), r in 0.1..2.0f64, beta in prop_oneof![0.1..100.0f64, Just(1e300)],
        margin in prop_oneof![0.0..1.0f64, Just(1e300)], x in state::<2>(),
    ) {
        let (Ok(b1), Ok(b2)) = (Ball::new(c1, r), Ball::new(c2, r)) else { return Ok(()); };
        let members = [b1.value(&x), b2.value(&x)];
        let hard = if members.iter().any(|m| m.is_nan()) { NAN } else { members[0].min(members[1]) };
        let scale = tolerance(scale_of(&x, c1.amax().max(c2.amax()) + r));
        let union = Union::new(vec![b1, b2]).unwrap();
        contract(&union, &x, hard, scale, false)?;
        prop_assert_eq!(union.value(&x).is_nan(), hard.is_nan());
        bound_holds(&union, &x, r, scale)?;
        let smooth = SmoothUnion::new(vec![b1, b2], beta).unwrap();
        let s = contract(&smooth, &x, NAN, 0.0, true)?;
        prop_assert_eq!(s.value.is_nan(), hard.is_nan());
        if hard.is_finite() {
            prop_assert!(s.value <= hard + scale && s.value >= hard - smooth.error_bound() - scale);
        }
        bound_holds(&smooth, &x, r, scale)?;
        let inflated = Inflated::new(b1, margin).unwrap();
        contract(&inflated, &x, members[0] - margin, scale + tolerance(margin), false)?;
        bound_holds(&inflated, &x, r, scale)?;
    }

    /// Modulation: NaN in, NaN out; at finite states a finite Gamma equal to 1 + h outside, unit
    /// (or zero at the centre) directions.
    #[test]
    fn modulation_follows_the_rule(c in state::<2>(), r in coordinate(), x in state::<2>()) {
        let Ok(ball) = Ball::new(c, r) else { return Ok(()); };
        let star = StarShape::flower(c, Flower { mean_radius: r, amplitude: 0.2 * r, lobes: 3, orientation: 0.0 }).unwrap();
        let gammas = [ball.gamma(&x), star.gamma(&x)];
        let directions = [ball.normal(&x), ball.reference_direction(&x), star.normal(&x), star.reference_direction(&x)];
        if !x.iter().all(|v| v.is_finite()) {
            prop_assert!(gammas.iter().all(|g| g.is_nan()));
            prop_assert!(directions.iter().all(|d| d.iter().all(|v| v.is_nan())));
            return Ok(());
        }
        for g in gammas {
            prop_assert!(g.is_nan() || g >= 0.0);
        }
        for d in directions {
            let n = d.norm();
            prop_assert!(d.iter().all(|v| v.is_nan()) || n == 0.0 || (n - 1.0).abs() < 1e-12, "{d:?}");
        }
        let h = ball.value(&x);
        if h > 0.0 {
            prop_assert!((gammas[0] - (1.0 + h)).abs() <= 1e-12 * (1.0 + h));
        }
    }

    /// The same shape at power-of-two scales gives the scaled answer (exactness for huge and tiny
    /// shapes without a reference formula: the star outline and its convex hull).
    #[test]
    fn power_of_two_scaling_is_exact(
        k in prop_oneof![-990..-300i32, 300..990i32],
        vertices in 3..200usize,
        probe in around::<2>(Vector2::new(0.3, -0.2), 1.0),
    ) {
        let star = flower_star();
        let s = 2f64.powi(k);
        let outline = star.outline(vertices).unwrap();
        let scaled_points: Vec<_> = (0..vertices)
            .map(|i| star.boundary_point(std::f64::consts::TAU * i as f64 / vertices as f64) * s)
            .collect();
        let scaled = Outline::new(&scaled_points).unwrap();
        let y = probe * s;
        let reference = outline.value(&probe) * s;
        contract(&scaled, &y, reference, tolerance(scale_of(&y, 2.0 * s)), false)?;
        let hull = ConvexPolygon::new(&scaled_points).unwrap();
        let unit_hull = ConvexPolygon::new(&scaled_points.iter().map(|p| p / s).collect::<Vec<_>>()).unwrap();
        contract(&hull, &y, unit_hull.value(&probe) * s, tolerance(scale_of(&y, 2.0 * s)), false)?;
    }
}

/// A point set with the degeneracies hulls trip on: lattice points (repeats, collinear and
/// coplanar subsets) with optional tiny perturbations, at any scale.
fn lattice_points<const N: usize>() -> impl Strategy<Value = (Vec<SVector<f64, N>>, f64)> {
    (
        proptest::collection::vec(proptest::collection::vec(-2i8..=2, N), 1..12),
        prop_oneof![Just(0.0), Just(1e-15), Just(1e-9), Just(1e-5)],
        proptest::collection::vec(-1.0..1.0f64, 12 * N),
        magnitude(),
    )
        .prop_map(|(cells, noise, jitter, size)| {
            let points = cells
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    SVector::<f64, N>::from_fn(|i, _| {
                        (f64::from(c[i]) + noise * jitter[k * N + i]) * size
                    })
                })
                .collect();
            (points, size)
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Degenerate point sets: a hull or a typed error; a hull contains every point and is no
    /// farther from a state than the nearest point.
    #[test]
    fn hulls_of_degenerate_points(
        (points2, size2) in lattice_points::<2>(),
        (points3, size3) in lattice_points::<3>(),
        probe2 in around::<2>(Vector2::zeros(), 2.0),
        probe3 in around::<3>(Vector3::zeros(), 2.0),
    ) {
        match ConvexPolygon::new(&points2) {
            Ok(polygon) => {
                let tol = tolerance(4.0 * size2);
                for p in &points2 {
                    prop_assert!(polygon.value(p) <= tol, "point {p:?} outside its hull: {}", polygon.value(p));
                }
                let y = probe2 * size2;
                let nearest = points2.iter().map(|p| hypot_norm(&(y - p))).fold(INF, f64::min);
                let tol = tolerance(scale_of(&y, 4.0 * size2));
                let s = contract(&polygon, &y, polygon_sdf(&polygon.vertices(), &y), tol, false)?;
                prop_assert!(s.value.is_nan() || s.value <= nearest + tol);
            }
            Err(e) => prop_assert!(matches!(e, Error::TooFew { .. } | Error::Degenerate { .. }), "{e:?}"),
        }
        match ConvexPolyhedron::new(&points3) {
            Ok(polyhedron) => {
                let tol = tolerance(4.0 * size3);
                for p in &points3 {
                    prop_assert!(polyhedron.value(p) <= tol, "point {p:?} outside its hull: {}", polyhedron.value(p));
                }
                let y = probe3 * size3;
                let nearest = points3.iter().map(|p| hypot_norm(&(y - p))).fold(INF, f64::min);
                let s = contract(&polyhedron, &y, NAN, 0.0, false)?;
                prop_assert!(s.value.is_nan() || s.value <= nearest + tolerance(scale_of(&y, 4.0 * size3)));
            }
            Err(e) => prop_assert!(matches!(e, Error::TooFew { .. } | Error::Degenerate { .. }), "{e:?}"),
        }
    }

    /// Random polygons on a small lattice (crossing, touching, collinear, clockwise): an outline
    /// only when simple and counter-clockwise, then exact against the brute force.
    #[test]
    fn outlines_of_arbitrary_polygons(
        (points, size) in lattice_points::<2>(),
        probe in around::<2>(Vector2::zeros(), 2.0),
    ) {
        match Outline::new(&points) {
            Ok(outline) => {
                let y = probe * size;
                contract(&outline, &y, polygon_sdf(&points, &y), tolerance(scale_of(&y, 4.0 * size)), false)?;
                // A simple counter-clockwise polygon: positive area.
                let n = points.len();
                // Relative to the first vertex and in units of the size: no cancellation.
                let unit: Vec<_> = points.iter().map(|p| (p - points[0]) / size).collect();
                let area2: f64 = (0..n).map(|i| unit[i].perp(&unit[(i + 1) % n])).sum();
                prop_assert!(area2 > 0.0);
            }
            Err(e) => prop_assert!(
                matches!(e, Error::TooFew { .. } | Error::BadWinding { .. } | Error::TooSmall { .. } | Error::Degenerate { .. }),
                "{e:?}"
            ),
        }
    }
}
