//! `import dsreach`: Python bindings of dsreach, numpy in and out.
//!
//! A thin layer over the Rust crates, so that a researcher can certify and filter a DS motion
//! policy from Python: the DS policies of `ds-models` (linear, spiral, LPV-DS, stable Neural
//! ODE), the obstacles h(x) of `geometry`, the reachability value function
//! V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) of `reach-value` (paper, Eq.
//! truncated-value), the filters of `safety-qp` (Eq. qp-safety and the baselines), LPV-DS
//! learning of `ds-learn`, the datasets of `datasets` and the closed-loop runs and Table I
//! metrics of `closed-loop`. Every call copies its numpy arguments into plain Rust data, releases
//! the GIL for the Rust work (`Python::detach`), and returns float64 arrays; batches (a leading
//! axis of states) are evaluated in one call. Errors are typed Python exceptions carrying the Rust
//! error's message (module `errors`).
//!
//! Boundary: no maths here (every number comes from the crates bound); the only I/O is the
//! datasets crate's (reading LASA / CLFD files). States of dimension 2 and 3 are bound.

mod arrays;
mod errors;
mod filters;
mod learn;
mod models;
mod shapes;
mod sim;
mod values;

use pyo3::prelude::*;

/// The Python module `dsreach`.
#[pymodule]
fn dsreach(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<models::PyDs>()?;
    m.add_class::<models::LinearDs>()?;
    m.add_class::<models::SpiralDs>()?;
    m.add_class::<models::LpvDs>()?;
    m.add_class::<models::StableNode>()?;
    m.add_class::<shapes::PyShape>()?;
    m.add_class::<shapes::Ball>()?;
    m.add_class::<shapes::Cuboid>()?;
    m.add_class::<shapes::Capsule>()?;
    m.add_class::<shapes::StarShape>()?;
    m.add_class::<shapes::ConvexPolygon>()?;
    m.add_class::<shapes::ConvexPolyhedron>()?;
    m.add_class::<shapes::Union>()?;
    m.add_class::<shapes::SmoothUnion>()?;
    m.add_class::<shapes::Inflated>()?;
    m.add_class::<values::PyValue>()?;
    m.add_class::<values::PyClosedFormValue>()?;
    m.add_class::<values::PyRolloutValue>()?;
    m.add_class::<values::PySoftminValue>()?;
    m.add_class::<values::PyLearnedValue>()?;
    m.add_function(wrap_pyfunction!(values::value, m)?)?;
    m.add_function(wrap_pyfunction!(values::value_grid, m)?)?;
    m.add_class::<filters::PyFilter>()?;
    m.add_class::<filters::PyBarrierFilter>()?;
    m.add_class::<filters::PyCbfOnV>()?;
    m.add_class::<filters::PyStackedFilter>()?;
    m.add_class::<filters::PyLyapunovSlackFilter>()?;
    m.add_class::<filters::PyCbfOnH>()?;
    m.add_class::<filters::PyModulationFilter>()?;
    m.add_class::<filters::PyNominal>()?;
    m.add_function(wrap_pyfunction!(learn::fit_lpvds, m)?)?;
    m.add_function(wrap_pyfunction!(learn::load_lasa, m)?)?;
    m.add_function(wrap_pyfunction!(learn::load_clfd, m)?)?;
    m.add_class::<sim::PyTrace>()?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::metrics, m)?)?;
    Ok(())
}
