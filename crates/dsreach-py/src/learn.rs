//! Learning a certified LPV-DS from demonstrations (ds-learn) and loading LASA / CLFD (datasets).

use crate::arrays::{self, output};
use crate::errors::{Failure, Result};
use crate::models::LpvDs;
use ds_learn::{ClusterFeatures, LpvSettings, Trajectory};
use nalgebra::Vector2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// `fit_lpvds`'s settings from the keywords (None: `LpvSettings::default()`'s): the GMM seed,
/// the largest K tried by BIC, and what is clustered (`direction_weight` None: the better of the
/// default weights; 0: positions only; w > 0: positions and velocity directions weighted by w).
pub fn lpv_settings(
    seed: Option<u64>,
    max_components: Option<usize>,
    direction_weight: Option<f64>,
) -> LpvSettings {
    let mut s = LpvSettings::default();
    if let Some(seed) = seed {
        s.gmm.seed = seed;
    }
    if let Some(k) = max_components {
        s.gmm.max_components = k;
    }
    match direction_weight {
        None => {}
        Some(0.0) => s.features = ClusterFeatures::Position,
        Some(weight) => s.features = ClusterFeatures::PositionAndDirection { weight },
    }
    s
}

fn trajectories(obj: &Bound<'_, PyAny>, what: &str) -> Result<Vec<Vec<Vector2<f64>>>> {
    // A 3-D array (demos, T, 2) or a sequence of (T_i, 2) arrays.
    if let Ok(a) = arrays::array(obj, what) {
        if let [d, t, 2] = a.shape.as_slice() {
            return Ok(a
                .data
                .chunks_exact(t * 2)
                .take(*d)
                .map(|demo| {
                    demo.chunks_exact(2)
                        .map(|p| Vector2::new(p[0], p[1]))
                        .collect()
                })
                .collect());
        }
    }
    let mut out = Vec::new();
    for item in obj.try_iter()? {
        out.push(arrays::points::<2>(&item?, what)?);
    }
    Ok(out)
}

/// Fits a certified LPV-DS (Sec. "LPV-DS"; GMM by BIC, then P from the data, then the A_k under
/// A_k^T P + P A_k <= -eps I) to planar demonstrations: `positions` and `velocities` are each a
/// list of (T_i, 2) arrays (m, m/s) or a (demos, T, 2) array; `attractor` defaults to the origin
/// (LASA's). `seed` (GMM initialisation) and `max_components` (largest K tried by BIC) default
/// to `ds_learn::LpvSettings::default()`'s, with which JShape gives the committed
/// `fixtures/models/lpvds_jshape.json`. The GIL is released during the fit. Returns the certified `LpvDs`; an uncertified
/// model is never returned (`LearningError` instead).
#[pyfunction]
#[pyo3(signature = (positions, velocities, attractor = None, *, seed = None, max_components = None, direction_weight = None))]
pub fn fit_lpvds(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    velocities: &Bound<'_, PyAny>,
    attractor: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
    max_components: Option<usize>,
    direction_weight: Option<f64>,
) -> Result<Py<LpvDs>> {
    let p = trajectories(positions, "positions")?;
    let v = trajectories(velocities, "velocities")?;
    if p.len() != v.len() || p.is_empty() {
        return Err(Failure::shape(format!(
            "positions and velocities must hold the same number (> 0) of demonstrations, found {} and {}",
            p.len(),
            v.len()
        )));
    }
    let demos: Vec<Trajectory> = p
        .into_iter()
        .zip(v)
        .map(|(positions, velocities)| Trajectory {
            positions,
            velocities,
        })
        .collect();
    let attractor = match attractor {
        Some(a) => arrays::vector::<2>(a, "attractor")?,
        None => Vector2::zeros(),
    };
    let settings = lpv_settings(seed, max_components, direction_weight);
    let fit = py.detach(move || ds_learn::fit_lpvds(&demos, attractor, &settings, &mut |_| {}))?;
    Ok(Py::new(py, LpvDs::build(fit.ds.parameters().clone())?)?)
}

fn source(data_dir: Option<std::path::PathBuf>) -> datasets::Source {
    let s = datasets::Source::from_env();
    match data_dir {
        Some(d) => s.with_data_dir(d),
        None => s,
    }
}

/// Loads a LASA handwriting shape (e.g. "JShape") in SI units: a dict with `name`, `dt` (s),
/// `path` (the file read) and `demonstrations`, a list of dicts with `times` (T,), `positions`
/// (T, 2) in m and `velocities` (T, 2) in m/s. Looks in `data_dir` (else `$DSREACH_DATA_DIR`),
/// then the cache, then downloads once (checksums checked); `DatasetError` when it cannot.
#[pyfunction]
#[pyo3(signature = (name, data_dir = None))]
pub fn load_lasa<'py>(
    py: Python<'py>,
    name: &str,
    data_dir: Option<std::path::PathBuf>,
) -> Result<Bound<'py, PyDict>> {
    let src = source(data_dir);
    let name = name.to_owned();
    let shape = py.detach(move || datasets::load_lasa(&name, &src))?;
    let d = PyDict::new(py);
    d.set_item("name", &shape.name)?;
    d.set_item("dt", shape.dt)?;
    d.set_item("path", shape.provenance.path.display().to_string())?;
    let demos = PyList::empty(py);
    for demo in &shape.demonstrations {
        let t = demo.times.len();
        let e = PyDict::new(py);
        e.set_item("times", output(py, demo.times.clone(), &[t])?)?;
        e.set_item("positions", flat2(py, &demo.positions)?)?;
        e.set_item("velocities", flat2(py, &demo.velocities)?)?;
        demos.append(e)?;
    }
    d.set_item("demonstrations", demos)?;
    Ok(d)
}

fn flat2<'py>(py: Python<'py>, points: &[Vector2<f64>]) -> Result<Bound<'py, PyAny>> {
    let data: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    output(py, data, &[points.len(), 2])
}

/// Loads a CLFD task (e.g. "pouring") in SI units: a list of dicts with `positions` (T, 3) in m
/// and `orientations` (T, 4), unit quaternions scalar first (w, x, y, z). Same search as
/// `load_lasa`.
#[pyfunction]
#[pyo3(signature = (task, data_dir = None))]
pub fn load_clfd<'py>(
    py: Python<'py>,
    task: &str,
    data_dir: Option<std::path::PathBuf>,
) -> Result<Bound<'py, PyList>> {
    let src = source(data_dir);
    let task = task.to_owned();
    let (demos, _) = py.detach(move || datasets::load_clfd(&task, &src))?;
    let list = PyList::empty(py);
    for demo in &demos {
        let t = demo.positions.len();
        let e = PyDict::new(py);
        let p: Vec<f64> = demo
            .positions
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        let q: Vec<f64> = demo
            .orientations
            .iter()
            .flat_map(|q| [q.w, q.i, q.j, q.k])
            .collect();
        e.set_item("positions", output(py, p, &[t, 3])?)?;
        e.set_item("orientations", output(py, q, &[t, 4])?)?;
        list.append(e)?;
    }
    Ok(list)
}
