//! Closed-loop runs of a filtered DS and the metrics of the paper's tables (closed-loop).

use crate::arrays::{self, output};
use crate::errors::{Failure, Result};
use crate::filters::{status_name, AnyFilter, PyFilter};
use crate::models::{AnyModel, PyDs};
use closed_loop::{MetricSettings, Metrics, RunOutcome, RunSettings, Trace};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// A run's settings: RK4 `step` and `duration` (s), `goal_tolerance` (m), whether to stop at
/// the goal, and the `stall_speed` (m/s) under which a run away from the goal has stalled.
pub fn run_settings(
    step: f64,
    duration: f64,
    goal_tolerance: f64,
    stop_at_goal: bool,
    stall_speed: f64,
) -> RunSettings {
    RunSettings::default()
        .with_step(step)
        .with_duration(duration)
        .with_goal_tolerance(goal_tolerance)
        .with_stop_at_goal(stop_at_goal)
        .with_stall_speed(stall_speed)
}

/// The metrics' settings: eps of the intervention rate (m/s) and the boundary band (m).
pub fn metric_settings(intervention_threshold: f64, boundary_band: f64) -> MetricSettings {
    MetricSettings::default()
        .with_intervention_threshold(intervention_threshold)
        .with_boundary_band(boundary_band)
}

/// A trace in one of the bound dimensions.
enum AnyTrace {
    D2(Trace<2>),
    D3(Trace<3>),
}

/// A closed-loop run: the samples (one per RK4 step) and how it ended.
#[pyclass(module = "dsreach", name = "Trace", frozen)]
pub struct PyTrace {
    trace: AnyTrace,
}

fn outcome_text(o: &RunOutcome) -> String {
    match o {
        RunOutcome::Reached { time } => format!("reached at {time} s"),
        RunOutcome::Stalled { distance, .. } => format!("stalled {distance} m from the goal"),
        RunOutcome::TimedOut { distance } => format!("timed out {distance} m from the goal"),
        RunOutcome::Failed { time, error } => format!("filter failed at {time} s: {error}"),
        RunOutcome::NotFinite { time, what } => format!("{what} not finite at {time} s"),
    }
}

fn columns<'py, const N: usize>(py: Python<'py>, t: &Trace<N>) -> Result<Bound<'py, PyDict>> {
    let n = t.samples.len();
    let d = PyDict::new(py);
    let vec_column = |f: &dyn Fn(&closed_loop::Sample<N>) -> [f64; N]| -> Vec<f64> {
        t.samples.iter().flat_map(f).collect()
    };
    d.set_item(
        "times",
        output(py, t.samples.iter().map(|s| s.time).collect(), &[n])?,
    )?;
    d.set_item(
        "states",
        output(py, vec_column(&|s| s.state.into()), &[n, N])?,
    )?;
    d.set_item(
        "commands",
        output(py, vec_column(&|s| s.command.into()), &[n, N])?,
    )?;
    d.set_item(
        "nominals",
        output(py, vec_column(&|s| s.nominal.into()), &[n, N])?,
    )?;
    d.set_item(
        "corrections",
        output(py, vec_column(&|s| s.correction.into()), &[n, N])?,
    )?;
    d.set_item(
        "values",
        output(
            py,
            t.samples
                .iter()
                .map(|s| s.value.unwrap_or(f64::NAN))
                .collect(),
            &[n],
        )?,
    )?;
    d.set_item(
        "safety",
        output(py, t.samples.iter().map(|s| s.safety).collect(), &[n])?,
    )?;
    d.set_item(
        "statuses",
        PyList::new(py, t.samples.iter().map(|s| status_name(s.status)))?,
    )?;
    Ok(d)
}

#[pymethods]
impl PyTrace {
    /// The samples as arrays: a dict with `times` (n,), `states`, `commands`, `nominals`,
    /// `corrections` (n, N), `values` V (n,; NaN where the filter has no V), `safety` h (n,) and
    /// `statuses` (n strings).
    fn arrays<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        match &self.trace {
            AnyTrace::D2(t) => columns(py, t),
            AnyTrace::D3(t) => columns(py, t),
        }
    }

    /// How the run ended, in words ("reached at ...", "stalled ...", "timed out ...", "filter
    /// failed ...", "... not finite ...").
    #[getter]
    fn outcome(&self) -> String {
        match &self.trace {
            AnyTrace::D2(t) => outcome_text(&t.outcome),
            AnyTrace::D3(t) => outcome_text(&t.outcome),
        }
    }

    /// Whether the run reached the goal.
    #[getter]
    fn reached(&self) -> bool {
        let o = match &self.trace {
            AnyTrace::D2(t) => &t.outcome,
            AnyTrace::D3(t) => &t.outcome,
        };
        matches!(o, RunOutcome::Reached { .. })
    }

    /// The lowest h at any RK4 stage (m), NaN for an empty run.
    #[getter]
    fn lowest_safety(&self) -> f64 {
        match &self.trace {
            AnyTrace::D2(t) => t.lowest_safety.map_or(f64::NAN, |l| l.value),
            AnyTrace::D3(t) => t.lowest_safety.map_or(f64::NAN, |l| l.value),
        }
    }

    fn __len__(&self) -> usize {
        match &self.trace {
            AnyTrace::D2(t) => t.samples.len(),
            AnyTrace::D3(t) => t.samples.len(),
        }
    }
}

/// Simulates x_dot = filter(x) from `x0` with RK4 (the filter at every stage; closed-loop's
/// `simulate`), the GIL released; `ds` is the DS whose attractor is the goal. Returns a `Trace`.
#[pyfunction]
#[pyo3(signature = (ds, filter, x0, *, step, duration, goal_tolerance, stall_speed, stop_at_goal = false))]
pub fn simulate(
    py: Python<'_>,
    ds: PyRef<'_, PyDs>,
    filter: PyRef<'_, PyFilter>,
    x0: &Bound<'_, PyAny>,
    step: f64,
    duration: f64,
    goal_tolerance: f64,
    stall_speed: f64,
    stop_at_goal: bool,
) -> Result<PyTrace> {
    let settings = run_settings(step, duration, goal_tolerance, stop_at_goal, stall_speed);
    let trace = match (&ds.model, &filter.filter) {
        (AnyModel::D2(m), AnyFilter::D2(f)) => {
            let (d, f) = (m.ds.clone(), f.clone());
            let x0 = arrays::vector::<2>(x0, "x0")?;
            AnyTrace::D2(py.detach(move || closed_loop::simulate(&d, &*f, x0, &settings))?)
        }
        (AnyModel::D3(m), AnyFilter::D3(f)) => {
            let (d, f) = (m.ds.clone(), f.clone());
            let x0 = arrays::vector::<3>(x0, "x0")?;
            AnyTrace::D3(py.detach(move || closed_loop::simulate(&d, &*f, x0, &settings))?)
        }
        _ => {
            return Err(Failure::shape(
                "the DS and the filter have different dimensions",
            ))
        }
    };
    Ok(PyTrace { trace })
}

fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("intervention_rate", m.intervention_rate)?;
    d.set_item("total_effort", m.total_effort)?;
    d.set_item("peak_correction", m.peak_correction)?;
    d.set_item("path_deviation", m.path_deviation)?;
    d.set_item("min_h", m.min_safety)?;
    d.set_item("goal_time", m.goal_time)?;
    d.set_item("intervention_lead", m.intervention_lead)?;
    d.set_item("active_fraction", m.active_fraction)?;
    d.set_item("boundary_distance", m.boundary_distance)?;
    d.set_item("jerk_rms", m.jerk_rms)?;
    Ok(d)
}

/// The metrics of Table I and the SE(3) table of `run` against `nominal` (same start and step):
/// a dict with `intervention_rate`, `total_effort`, `peak_correction`, `path_deviation`, `min_h`,
/// `goal_time`, `intervention_lead`, `active_fraction`, `boundary_distance`, `jerk_rms`.
/// `intervention_threshold` eps (m/s): a step intervenes when ||u|| > eps; `boundary_band` (m).
#[pyfunction]
#[pyo3(signature = (run, nominal, *, intervention_threshold, boundary_band = 0.1))]
pub fn metrics<'py>(
    py: Python<'py>,
    run: PyRef<'py, PyTrace>,
    nominal: PyRef<'py, PyTrace>,
    intervention_threshold: f64,
    boundary_band: f64,
) -> Result<Bound<'py, PyDict>> {
    let settings = metric_settings(intervention_threshold, boundary_band);
    let m = match (&run.trace, &nominal.trace) {
        (AnyTrace::D2(r), AnyTrace::D2(n)) => Metrics::of(r, n, &settings),
        (AnyTrace::D3(r), AnyTrace::D3(n)) => Metrics::of(r, n, &settings),
        _ => return Err(Failure::shape("the two traces have different dimensions")),
    };
    metrics_dict(py, &m)
}
