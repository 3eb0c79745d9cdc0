//! The obstacles h(x) (geometry): signed distances, negative inside (Assumption 3's failure set
//! {h < 0}).

use crate::arrays::{self, States};
use crate::errors::{Failure, Result};
use crate::models::shaped;
use crate::models::sub;
use geometry::{ModulationGeometry, SafetyFunction};
use nalgebra::{SMatrix, SVector, Vector2};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::PyClassInitializer;
use std::sync::Arc;

/// What modulation needs of an obstacle: h and its modulation geometry (Gamma, the normal, the
/// reference point).
pub trait Modulated<const N: usize>: SafetyFunction<N> + ModulationGeometry<N> {}

impl<const N: usize, T: SafetyFunction<N> + ModulationGeometry<N>> Modulated<N> for T {}

/// An obstacle of dimension N: its safety function, and its modulation geometry where it has one
/// (balls and star shapes).
#[derive(Clone)]
pub struct ShapeN<const N: usize> {
    /// h and grad h.
    pub safety: Arc<dyn SafetyFunction<N>>,
    /// Gamma, the normal and the reference point, for `ModulationFilter`.
    pub modulation: Option<Arc<dyn Modulated<N>>>,
}

/// An obstacle in one of the bound dimensions.
#[derive(Clone)]
pub enum AnyShape {
    /// Planar.
    D2(ShapeN<2>),
    /// Spatial.
    D3(ShapeN<3>),
}

impl AnyShape {
    /// N.
    pub fn dim(&self) -> usize {
        match self {
            AnyShape::D2(_) => 2,
            AnyShape::D3(_) => 3,
        }
    }
}

fn plain<const N: usize, S: SafetyFunction<N> + 'static>(s: S) -> ShapeN<N> {
    ShapeN {
        safety: Arc::new(s),
        modulation: None,
    }
}

fn modulated<const N: usize, S: SafetyFunction<N> + ModulationGeometry<N> + 'static>(
    s: S,
) -> ShapeN<N> {
    let shared = Arc::new(s);
    ShapeN {
        safety: shared.clone(),
        modulation: Some(shared),
    }
}

fn evaluate<const N: usize>(
    safety: &Arc<dyn SafetyFunction<N>>,
    s: &States,
) -> (Vec<f64>, Vec<f64>) {
    let mut h = Vec::with_capacity(s.rows);
    let mut g = Vec::with_capacity(s.rows * N);
    for i in 0..s.rows {
        let v = safety.evaluate(&s.state::<N>(i));
        h.push(v.value);
        g.extend_from_slice(v.gradient.as_slice());
    }
    (h, g)
}

/// An obstacle: the safety function h(x), the signed distance to its surface (negative inside;
/// paper, Sec. "Backward Reachability and the Value Function"). Built by `Ball`, `Box`,
/// `Capsule`, `StarShape`, `ConvexPolygon`, `ConvexPolyhedron`, `Union`, `SmoothUnion` or
/// `Inflated`.
#[pyclass(module = "dsreach", name = "Obstacle", subclass, frozen)]
pub struct PyShape {
    pub(crate) shape: AnyShape,
    label: &'static str,
}

impl PyShape {
    fn new(shape: AnyShape, label: &'static str) -> Self {
        PyShape { shape, label }
    }
}

#[pymethods]
impl PyShape {
    /// The state dimension N (2 or 3).
    #[getter]
    fn dim(&self) -> usize {
        self.shape.dim()
    }

    /// (h, grad h) at x: a float and (N,) for one state, (n,) and (n, N) for a batch (n, N).
    /// NaN at a non-finite state (never a finite, safe-looking value).
    fn h<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyTuple>> {
        let n = self.shape.dim();
        let s = arrays::states(x, n, "x")?;
        let (rows, batch) = (s.rows, s.batch);
        let (h, g) = match &self.shape {
            AnyShape::D2(m) => {
                let safety = m.safety.clone();
                py.detach(move || evaluate(&safety, &s))
            }
            AnyShape::D3(m) => {
                let safety = m.safety.clone();
                py.detach(move || evaluate(&safety, &s))
            }
        };
        let h = shaped(py, h, rows, batch, &[])?;
        let g = shaped(py, g, rows, batch, &[n])?;
        Ok(PyTuple::new(py, [h, g])?)
    }

    fn __repr__(&self) -> String {
        format!("{} (N = {})", self.label, self.shape.dim())
    }
}

/// Reads an obstacle or a sequence of obstacles (a sequence of several is their `Union`).
pub fn obstacle_or_union(obj: &Bound<'_, PyAny>) -> Result<AnyShape> {
    if let Ok(s) = obj.cast::<PyShape>() {
        return Ok(s.get().shape.clone());
    }
    let list = shape_list(obj)?;
    if list.len() == 1 {
        return Ok(list[0].clone());
    }
    union_of(&list)
}

/// Reads a non-empty sequence of obstacles of one dimension.
pub fn shape_list(obj: &Bound<'_, PyAny>) -> Result<Vec<AnyShape>> {
    if let Ok(s) = obj.cast::<PyShape>() {
        return Ok(vec![s.get().shape.clone()]);
    }
    let mut list = Vec::new();
    for item in obj.try_iter().map_err(|_| {
        Failure::invalid(
            crate::errors::Class::Geometry,
            "NotAnObstacle",
            "expected an Obstacle or a sequence of Obstacles",
        )
    })? {
        let item = item?;
        let s = item.cast::<PyShape>().map_err(|_| {
            Failure::invalid(
                crate::errors::Class::Geometry,
                "NotAnObstacle",
                "expected a sequence of Obstacles",
            )
        })?;
        list.push(s.get().shape.clone());
    }
    if list.is_empty() {
        return Err(Failure::invalid(
            crate::errors::Class::Geometry,
            "NoObstacle",
            "at least one obstacle is needed",
        ));
    }
    if list.iter().any(|s| s.dim() != list[0].dim()) {
        return Err(Failure::shape("obstacles of different dimensions"));
    }
    Ok(list)
}

fn members<const N: usize>(
    list: &[AnyShape],
    pick: impl Fn(&AnyShape) -> Option<&ShapeN<N>>,
) -> Vec<Arc<dyn SafetyFunction<N>>> {
    list.iter()
        .filter_map(|s| pick(s).map(|m| m.safety.clone()))
        .collect()
}

fn pick2(s: &AnyShape) -> Option<&ShapeN<2>> {
    match s {
        AnyShape::D2(m) => Some(m),
        AnyShape::D3(_) => None,
    }
}

fn pick3(s: &AnyShape) -> Option<&ShapeN<3>> {
    match s {
        AnyShape::D3(m) => Some(m),
        AnyShape::D2(_) => None,
    }
}

fn union_of(list: &[AnyShape]) -> Result<AnyShape> {
    Ok(match list[0].dim() {
        2 => AnyShape::D2(plain(geometry::Union::new(members(list, pick2))?)),
        _ => AnyShape::D3(plain(geometry::Union::new(members(list, pick3))?)),
    })
}

/// The ball {||x - c|| <= r} in 2-D or 3-D: h = ||x - c|| - r.
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct Ball;

#[pymethods]
impl Ball {
    #[new]
    #[pyo3(signature = (centre, radius))]
    fn new(centre: &Bound<'_, PyAny>, radius: f64) -> Result<PyClassInitializer<Self>> {
        let c = arrays::point(centre, "centre")?;
        let shape = if c.len() == 2 {
            AnyShape::D2(modulated(geometry::Ball::new(
                SVector::from_column_slice(&c),
                radius,
            )?))
        } else {
            AnyShape::D3(modulated(geometry::Ball::new(
                SVector::from_column_slice(&c),
                radius,
            )?))
        };
        Ok(sub!(Ball, PyShape::new(shape, "Ball")))
    }
}

fn cuboid<const N: usize>(
    centre: Vec<f64>,
    half_extents: &Bound<'_, PyAny>,
    rotation: Option<&Bound<'_, PyAny>>,
) -> Result<ShapeN<N>> {
    let rotation = match rotation {
        Some(r) => arrays::matrix::<N>(r, "rotation")?,
        None => SMatrix::identity(),
    };
    Ok(plain(geometry::Cuboid::new(
        SVector::from_column_slice(&centre),
        arrays::vector::<N>(half_extents, "half_extents")?,
        rotation,
    )?))
}

/// An oriented box: `centre`, `half_extents` (N,) and optionally `rotation` (N, N), whose
/// columns are the box axes in the world frame (default: axis-aligned).
#[pyclass(module = "dsreach", name = "Box", extends = PyShape, frozen)]
pub struct Cuboid;

#[pymethods]
impl Cuboid {
    #[new]
    #[pyo3(signature = (centre, half_extents, rotation = None))]
    fn new(
        centre: &Bound<'_, PyAny>,
        half_extents: &Bound<'_, PyAny>,
        rotation: Option<&Bound<'_, PyAny>>,
    ) -> Result<PyClassInitializer<Self>> {
        let c = arrays::point(centre, "centre")?;
        let shape = if c.len() == 2 {
            AnyShape::D2(cuboid::<2>(c, half_extents, rotation)?)
        } else {
            AnyShape::D3(cuboid::<3>(c, half_extents, rotation)?)
        };
        Ok(sub!(Cuboid, PyShape::new(shape, "Box")))
    }
}

/// The capsule of points within `radius` of the segment from `a` to `b`.
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct Capsule;

#[pymethods]
impl Capsule {
    #[new]
    #[pyo3(signature = (a, b, radius))]
    fn new(
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        radius: f64,
    ) -> Result<PyClassInitializer<Self>> {
        let pa = arrays::point(a, "a")?;
        let shape = if pa.len() == 2 {
            AnyShape::D2(plain(geometry::Capsule::new(
                SVector::from_column_slice(&pa),
                arrays::vector::<2>(b, "b")?,
                radius,
            )?))
        } else {
            AnyShape::D3(plain(geometry::Capsule::new(
                SVector::from_column_slice(&pa),
                arrays::vector::<3>(b, "b")?,
                radius,
            )?))
        };
        Ok(sub!(Capsule, PyShape::new(shape, "Capsule")))
    }
}

/// The planar flower star shape r(phi) = mean_radius + amplitude cos(lobes (phi - orientation))
/// around `centre` (the obstacle of the paper's head-on figure); h is its radial margin.
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct StarShape;

#[pymethods]
impl StarShape {
    #[new]
    #[pyo3(signature = (centre, mean_radius, amplitude, lobes, orientation = 0.0))]
    fn new(
        centre: &Bound<'_, PyAny>,
        mean_radius: f64,
        amplitude: f64,
        lobes: u32,
        orientation: f64,
    ) -> Result<PyClassInitializer<Self>> {
        let star = geometry::StarShape::flower(
            arrays::vector::<2>(centre, "centre")?,
            geometry::Flower {
                mean_radius,
                amplitude,
                lobes,
                orientation,
            },
        )?;
        Ok(sub!(
            StarShape,
            PyShape::new(AnyShape::D2(modulated(star)), "StarShape")
        ))
    }
}

/// The convex hull of planar `points` (m, 2).
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct ConvexPolygon;

#[pymethods]
impl ConvexPolygon {
    #[new]
    #[pyo3(signature = (points))]
    fn new(points: &Bound<'_, PyAny>) -> Result<PyClassInitializer<Self>> {
        let p: Vec<Vector2<f64>> = arrays::points::<2>(points, "points")?;
        Ok(sub!(
            ConvexPolygon,
            PyShape::new(
                AnyShape::D2(plain(geometry::ConvexPolygon::new(&p)?)),
                "ConvexPolygon",
            ),
        ))
    }
}

/// The convex hull of spatial `points` (m, 3).
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct ConvexPolyhedron;

#[pymethods]
impl ConvexPolyhedron {
    #[new]
    #[pyo3(signature = (points))]
    fn new(points: &Bound<'_, PyAny>) -> Result<PyClassInitializer<Self>> {
        let p = arrays::points::<3>(points, "points")?;
        Ok(sub!(
            ConvexPolyhedron,
            PyShape::new(
                AnyShape::D3(plain(geometry::ConvexPolyhedron::new(&p)?)),
                "ConvexPolyhedron",
            ),
        ))
    }
}

/// The union of obstacles (hard min of their h); V of a union is the min of the members' V.
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct Union;

#[pymethods]
impl Union {
    #[new]
    #[pyo3(signature = (obstacles))]
    fn new(obstacles: &Bound<'_, PyAny>) -> Result<PyClassInitializer<Self>> {
        let list = shape_list(obstacles)?;
        Ok(sub!(Union, PyShape::new(union_of(&list)?, "Union")))
    }
}

/// The smooth union: softmin of the members' h with `sharpness` beta (1/m), which lies below
/// the hard min by at most ln(k)/beta (its `error_bound`).
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct SmoothUnion;

#[pymethods]
impl SmoothUnion {
    #[new]
    #[pyo3(signature = (obstacles, sharpness))]
    fn new(obstacles: &Bound<'_, PyAny>, sharpness: f64) -> Result<PyClassInitializer<Self>> {
        let list = shape_list(obstacles)?;
        let shape = match list[0].dim() {
            2 => AnyShape::D2(plain(geometry::SmoothUnion::new(
                members(&list, pick2),
                sharpness,
            )?)),
            _ => AnyShape::D3(plain(geometry::SmoothUnion::new(
                members(&list, pick3),
                sharpness,
            )?)),
        };
        Ok(sub!(SmoothUnion, PyShape::new(shape, "SmoothUnion")))
    }
}

/// An obstacle grown by a safety `margin` (m): h - margin.
#[pyclass(module = "dsreach", extends = PyShape, frozen)]
pub struct Inflated;

#[pymethods]
impl Inflated {
    #[new]
    #[pyo3(signature = (obstacle, margin))]
    fn new(obstacle: PyRef<'_, PyShape>, margin: f64) -> Result<PyClassInitializer<Self>> {
        let shape = match &obstacle.shape {
            AnyShape::D2(m) => {
                AnyShape::D2(plain(geometry::Inflated::new(m.safety.clone(), margin)?))
            }
            AnyShape::D3(m) => {
                AnyShape::D3(plain(geometry::Inflated::new(m.safety.clone(), margin)?))
            }
        };
        Ok(sub!(Inflated, PyShape::new(shape, "Inflated")))
    }
}
