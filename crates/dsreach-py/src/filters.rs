//! The safety filters (safety-qp): one call per control tick, x -> (command, correction, status).

use crate::arrays::{self, States};
use crate::errors::{Class, Failure, Result};
use crate::models::sub;
use crate::models::{shaped, AnyModel, GeneralDs, PyDs};
use crate::shapes::{obstacle_or_union, shape_list, AnyShape, Modulated};
use crate::values::{AnyValue, PyValue, Safety, ValueN};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use pyo3::PyClassInitializer;
use safety_qp::{
    BarrierFilter, BarrierSettings, CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, Escape,
    Fallback, FilterOutcome, FilterStatus, InfeasiblePolicy, LyapunovSlack, LyapunovSlackFilter,
    LyapunovSlackSettings, ModulationFilter, ModulationSettings, Nominal, Recovery, SafetyFilter,
    StackedFilter, StackedSettings, TailEffect,
};
use std::sync::Arc;

/// A filter of dimension N as the bindings hold it: a tick, and a reset of its memory.
pub trait Tick<const N: usize>: SafetyFilter<N> {
    /// Forgets what the filter remembers between ticks (the default filter's recovery state).
    fn reset(&self) {}
}

impl<const N: usize> Tick<N> for BarrierFilter<Vec<ValueN<N>>, N> {
    fn reset(&self) {
        BarrierFilter::reset(self)
    }
}
impl<const N: usize> Tick<N> for CbfOnV<GeneralDs<N>, ValueN<N>, Safety<N>> {}
impl<const N: usize> Tick<N> for StackedFilter<GeneralDs<N>, ValueN<N>, Safety<N>> {}
impl<const N: usize> Tick<N> for LyapunovSlackFilter<GeneralDs<N>, ValueN<N>, Safety<N>> {}
impl<const N: usize> Tick<N> for CbfOnH<GeneralDs<N>, Safety<N>> {}
impl<const N: usize> Tick<N> for Nominal<GeneralDs<N>, Safety<N>> {}
impl<const N: usize> Tick<N> for ModulationFilter<GeneralDs<N>, Arc<dyn Modulated<N>>> {}

/// A filter in one of the bound dimensions.
#[derive(Clone)]
pub enum AnyFilter {
    /// Planar.
    D2(Arc<dyn Tick<2>>),
    /// Spatial.
    D3(Arc<dyn Tick<3>>),
}

impl AnyFilter {
    /// N.
    pub fn dim(&self) -> usize {
        match self {
            AnyFilter::D2(_) => 2,
            AnyFilter::D3(_) => 3,
        }
    }
}

/// The status of a tick as a string: "passthrough", "corrected", "infeasible:priority:<kept>"
/// (the first `kept` rows in priority order enforced) or "infeasible:stop".
pub fn status_name(status: FilterStatus) -> String {
    match status {
        FilterStatus::Passthrough => "passthrough".into(),
        FilterStatus::Corrected => "corrected".into(),
        FilterStatus::Infeasible {
            fallback: Fallback::Priority { kept },
        } => format!("infeasible:priority:{kept}"),
        FilterStatus::Infeasible {
            fallback: Fallback::Stop,
        } => "infeasible:stop".into(),
    }
}

struct Ticks {
    commands: Vec<f64>,
    corrections: Vec<f64>,
    statuses: Vec<String>,
}

fn run_ticks<const N: usize>(f: &dyn Tick<N>, s: &States) -> Result<Ticks> {
    let mut out = Ticks {
        commands: Vec::with_capacity(s.rows * N),
        corrections: Vec::with_capacity(s.rows * N),
        statuses: Vec::with_capacity(s.rows),
    };
    for i in 0..s.rows {
        let tick: FilterOutcome<N> = f.filter(&s.state::<N>(i)).map_err(|e| {
            let failure = Failure::from(e);
            if s.batch {
                failure.context(format!("tick {i}"))
            } else {
                failure
            }
        })?;
        out.commands.extend_from_slice(tick.command.as_slice());
        out.corrections
            .extend_from_slice(tick.correction.as_slice());
        out.statuses.push(status_name(tick.status));
    }
    Ok(out)
}

/// A safety filter (paper, Sec. "The Safety Filter"): maps the state to a safe velocity command
/// f(x) + u. Built by `BarrierFilter` (the project's default), `CbfOnV` (Eq. qp-safety),
/// `StackedFilter`, `LyapunovSlackFilter` (Eq. qp-safety1), or the baselines `CbfOnH`,
/// `ModulationFilter` and `Nominal`.
#[pyclass(module = "dsreach", name = "Filter", subclass, frozen)]
pub struct PyFilter {
    pub(crate) filter: AnyFilter,
}

#[pymethods]
impl PyFilter {
    /// The state dimension N.
    #[getter]
    fn dim(&self) -> usize {
        self.filter.dim()
    }

    /// One tick at x (N,): (command (N,), correction u (N,), status str); a batch (n, N) runs n
    /// ticks in order (the filter's memory carries from one to the next) and gives (n, N),
    /// (n, N) and a list of n statuses. Status: "passthrough", "corrected",
    /// "infeasible:priority:<kept>" or "infeasible:stop". A tick with a non-finite state, f, V, h
    /// or command raises `FilterError` (never a "passthrough" or "corrected" tick).
    fn filter<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyTuple>> {
        let n = self.filter.dim();
        let s = arrays::states(x, n, "x")?;
        let (rows, batch) = (s.rows, s.batch);
        let out = match &self.filter {
            AnyFilter::D2(f) => {
                let f = f.clone();
                py.detach(move || run_ticks(&*f, &s))?
            }
            AnyFilter::D3(f) => {
                let f = f.clone();
                py.detach(move || run_ticks(&*f, &s))?
            }
        };
        let status = if batch {
            PyList::new(py, out.statuses)?.into_any()
        } else {
            pyo3::types::PyString::new(py, &out.statuses[0]).into_any()
        };
        Ok(PyTuple::new(
            py,
            [
                shaped(py, out.commands, rows, batch, &[n])?,
                shaped(py, out.corrections, rows, batch, &[n])?,
                status,
            ],
        )?)
    }

    /// Forgets what the filter remembers between ticks (which obstacles are in recovery).
    fn reset(&self) {
        match &self.filter {
            AnyFilter::D2(f) => f.reset(),
            AnyFilter::D3(f) => f.reset(),
        }
    }
}

fn infeasible(text: &str) -> Result<InfeasiblePolicy> {
    match text {
        "priority" => Ok(InfeasiblePolicy::Priority),
        "stop" => Ok(InfeasiblePolicy::Stop),
        other => Err(Failure::invalid(
            Class::Filter,
            "BadKeyword",
            format!("infeasible must be \"priority\" or \"stop\", found {other:?}"),
        )),
    }
}

/// `BarrierFilter`'s settings from the keywords (the rest at their defaults).
pub fn barrier_settings(
    value_gain: f64,
    safety_gain: f64,
    safety_margin: f64,
    recovery: Recovery,
    lyapunov: Option<LyapunovSlack>,
    infeasible: InfeasiblePolicy,
) -> BarrierSettings {
    BarrierSettings::default()
        .with_value_gain(value_gain)
        .with_safety_gain(safety_gain)
        .with_safety_margin(safety_margin)
        .with_recovery(recovery)
        .with_lyapunov(lyapunov)
        .with_infeasible(infeasible)
}

/// The escape recovery's settings (the rest at their defaults).
pub fn escape_settings(clearance: f64, max_speed: f64) -> Escape {
    Escape::default()
        .with_clearance(clearance)
        .with_max_speed(max_speed)
}

/// `CbfOnV`'s settings.
pub fn cbf_on_v_settings(value_gain: f64, infeasible: InfeasiblePolicy) -> CbfOnVSettings {
    CbfOnVSettings::default()
        .with_value_gain(value_gain)
        .with_infeasible(infeasible)
}

/// `StackedFilter`'s settings.
pub fn stacked_settings(
    value_gain: f64,
    safety_gain: f64,
    infeasible: InfeasiblePolicy,
) -> StackedSettings {
    StackedSettings::default()
        .with_value_gain(value_gain)
        .with_safety_gain(safety_gain)
        .with_infeasible(infeasible)
}

/// `LyapunovSlackFilter`'s settings.
pub fn lyapunov_slack_settings(
    value_gain: f64,
    lyapunov_gain: f64,
    slack_weight: f64,
    infeasible: InfeasiblePolicy,
) -> LyapunovSlackSettings {
    LyapunovSlackSettings::default()
        .with_value_gain(value_gain)
        .with_lyapunov_gain(lyapunov_gain)
        .with_slack_weight(slack_weight)
        .with_infeasible(infeasible)
}

/// `CbfOnH`'s settings.
pub fn cbf_on_h_settings(safety_gain: f64) -> CbfOnHSettings {
    CbfOnHSettings::default().with_safety_gain(safety_gain)
}

/// `ModulationFilter`'s settings.
pub fn modulation_settings(tail_effect: TailEffect) -> ModulationSettings {
    ModulationSettings::default().with_tail_effect(tail_effect)
}

fn values_of(obj: &Bound<'_, PyAny>) -> Result<Vec<AnyValue>> {
    if let Ok(v) = obj.cast::<PyValue>() {
        return Ok(vec![v.get().value.clone()]);
    }
    let mut list = Vec::new();
    for item in obj.try_iter()? {
        let item = item?;
        let v = item.cast::<PyValue>().map_err(|_| {
            Failure::invalid(
                Class::Filter,
                "NotAValueFunction",
                "expected a ValueFunction or a sequence of them (one per obstacle)",
            )
        })?;
        list.push(v.get().value.clone());
    }
    Ok(list)
}

fn split<const N: usize>(
    values: &[AnyValue],
    pick: impl Fn(&AnyValue) -> Option<&ValueN<N>>,
) -> Result<Vec<ValueN<N>>> {
    values
        .iter()
        .map(|v| {
            pick(v)
                .cloned()
                .ok_or_else(|| Failure::shape("value functions of different dimensions"))
        })
        .collect()
}

fn pick2(v: &AnyValue) -> Option<&ValueN<2>> {
    match v {
        AnyValue::D2(v) => Some(v),
        AnyValue::D3(_) => None,
    }
}

fn pick3(v: &AnyValue) -> Option<&ValueN<3>> {
    match v {
        AnyValue::D3(v) => Some(v),
        AnyValue::D2(_) => None,
    }
}

/// The project's default filter over k obstacles (1 to 16), one value function each, all on the
/// same DS: min ||u||^2 / 2 s.t. grad V_i . (f + u) + alpha_V V_i >= 0 (a CBF on each V_i, Eq.
/// qp-safety), grad h_i . (f + u) + alpha_h h_i >= 0 while obstacle i recovers from V_i < 0,
/// optionally the Lyapunov row with a slack (Eq. qp-safety1, `lyapunov_gain` and
/// `slack_weight`). `recovery`: "escape" (default: to x* under the h rows, following the
/// boundary when blocked), "plain" or "imminent" (with `within` s). `infeasible`: "priority" or
/// "stop".
#[pyclass(module = "dsreach", name = "BarrierFilter", extends = PyFilter, frozen)]
pub struct PyBarrierFilter;

#[pymethods]
impl PyBarrierFilter {
    #[new]
    #[pyo3(signature = (values, *, value_gain = 1.0, safety_gain = 3.0, safety_margin = 0.01, recovery = "escape", escape_clearance = 0.02, escape_max_speed = 1.0, within = None, lyapunov_gain = None, slack_weight = None, infeasible = "priority"))]
    fn new(
        values: &Bound<'_, PyAny>,
        value_gain: f64,
        safety_gain: f64,
        safety_margin: f64,
        recovery: &str,
        escape_clearance: f64,
        escape_max_speed: f64,
        within: Option<f64>,
        lyapunov_gain: Option<f64>,
        slack_weight: Option<f64>,
        infeasible: &str,
    ) -> Result<PyClassInitializer<Self>> {
        let recovery = match (recovery, within) {
            ("escape", None) => Recovery::Escape(escape_settings(escape_clearance, escape_max_speed)),
            ("plain", None) => Recovery::Plain,
            ("imminent", Some(within)) => Recovery::Imminent { within },
            _ => {
                return Err(Failure::invalid(
                    Class::Filter,
                    "BadKeyword",
                    format!("recovery must be \"escape\", \"plain\" or \"imminent\" (the last one with within=<s>), found {recovery:?} with within={within:?}"),
                ))
            }
        };
        let lyapunov = match (lyapunov_gain, slack_weight) {
            (None, None) => None,
            (Some(gain), Some(weight)) => Some(LyapunovSlack::new(gain, weight)),
            _ => {
                return Err(Failure::invalid(
                    Class::Filter,
                    "BadKeyword",
                    "lyapunov_gain and slack_weight go together",
                ))
            }
        };
        let settings = barrier_settings(
            value_gain,
            safety_gain,
            safety_margin,
            recovery,
            lyapunov,
            crate::filters::infeasible(infeasible)?,
        );
        let values = values_of(values)?;
        let Some(first) = values.first() else {
            return Err(Failure::invalid(
                Class::Filter,
                "NoObstacle",
                "BarrierFilter needs at least one value function",
            ));
        };
        let filter = match first.dim() {
            2 => AnyFilter::D2(Arc::new(BarrierFilter::new(
                split(&values, pick2)?,
                settings,
            )?)),
            _ => AnyFilter::D3(Arc::new(BarrierFilter::new(
                split(&values, pick3)?,
                settings,
            )?)),
        };
        Ok(sub!(PyBarrierFilter, PyFilter { filter }))
    }
}

macro_rules! on_value {
    ($value:expr, $v:ident => $build:expr) => {
        match &$value {
            AnyValue::D2($v) => AnyFilter::D2(Arc::new($build)),
            AnyValue::D3($v) => AnyFilter::D3(Arc::new($build)),
        }
    };
}

/// The paper's filter alone, Eq. (qp-safety): min ||u||^2 s.t. grad V . (f + u) + alpha_V V >= 0
/// (closed-form projection), with the DS and obstacle of `value`. Started from V < 0 it can
/// collide: prefer `BarrierFilter` unless x0 is in {V >= 0}.
#[pyclass(module = "dsreach", name = "CbfOnV", extends = PyFilter, frozen)]
pub struct PyCbfOnV;

#[pymethods]
impl PyCbfOnV {
    #[new]
    #[pyo3(signature = (value, *, value_gain = 1.0, infeasible = "priority"))]
    fn new(
        value: PyRef<'_, PyValue>,
        value_gain: f64,
        infeasible: &str,
    ) -> Result<PyClassInitializer<Self>> {
        let settings = cbf_on_v_settings(value_gain, crate::filters::infeasible(infeasible)?);
        let filter = on_value!(value.value, v => CbfOnV::new(v.ds_clone(), v.clone(), v.safety_clone(), settings)?);
        Ok(sub!(PyCbfOnV, PyFilter { filter }))
    }
}

/// CBF-on-V stacked with CBF-on-h (Sec. "Saddle point removal", as the paper has it).
#[pyclass(module = "dsreach", name = "StackedFilter", extends = PyFilter, frozen)]
pub struct PyStackedFilter;

#[pymethods]
impl PyStackedFilter {
    #[new]
    #[pyo3(signature = (value, *, value_gain = 1.0, safety_gain = 3.0, infeasible = "priority"))]
    fn new(
        value: PyRef<'_, PyValue>,
        value_gain: f64,
        safety_gain: f64,
        infeasible: &str,
    ) -> Result<PyClassInitializer<Self>> {
        let settings = stacked_settings(
            value_gain,
            safety_gain,
            crate::filters::infeasible(infeasible)?,
        );
        let filter = on_value!(value.value, v => StackedFilter::new(v.ds_clone(), v.clone(), v.safety_clone(), settings)?);
        Ok(sub!(PyStackedFilter, PyFilter { filter }))
    }
}

/// CBF-on-V with the Lyapunov condition relaxed by a slack, Eq. (qp-safety1):
/// grad V_L . (f + u) + alpha_VL V_L <= delta at a cost `slack_weight` delta^2.
#[pyclass(module = "dsreach", name = "LyapunovSlackFilter", extends = PyFilter, frozen)]
pub struct PyLyapunovSlackFilter;

#[pymethods]
impl PyLyapunovSlackFilter {
    #[new]
    #[pyo3(signature = (value, *, lyapunov_gain, slack_weight, value_gain = 1.0, infeasible = "priority"))]
    fn new(
        value: PyRef<'_, PyValue>,
        lyapunov_gain: f64,
        slack_weight: f64,
        value_gain: f64,
        infeasible: &str,
    ) -> Result<PyClassInitializer<Self>> {
        let settings = lyapunov_slack_settings(
            value_gain,
            lyapunov_gain,
            slack_weight,
            crate::filters::infeasible(infeasible)?,
        );
        let filter = on_value!(value.value, v => LyapunovSlackFilter::new(v.ds_clone(), v.clone(), v.safety_clone(), settings)?);
        Ok(sub!(PyLyapunovSlackFilter, PyFilter { filter }))
    }
}

fn dims(model: &AnyModel, shape: &AnyShape) -> Result<()> {
    if model.dim() == shape.dim() {
        Ok(())
    } else {
        Err(Failure::shape(format!(
            "the DS has dimension {} and the obstacle {}",
            model.dim(),
            shape.dim()
        )))
    }
}

/// The geometric baseline (Sec. "Geometric CBF"): min ||u||^2 s.t.
/// grad h . (f + u) + alpha_h h >= 0 (`safety_gain` alpha_h, 1/s; no default in the paper).
#[pyclass(module = "dsreach", name = "CbfOnH", extends = PyFilter, frozen)]
pub struct PyCbfOnH;

#[pymethods]
impl PyCbfOnH {
    #[new]
    #[pyo3(signature = (ds, obstacle, *, safety_gain))]
    fn new(
        ds: PyRef<'_, PyDs>,
        obstacle: &Bound<'_, PyAny>,
        safety_gain: f64,
    ) -> Result<PyClassInitializer<Self>> {
        let shape = obstacle_or_union(obstacle)?;
        dims(&ds.model, &shape)?;
        let settings = cbf_on_h_settings(safety_gain);
        let filter = match (&ds.model, &shape) {
            (AnyModel::D2(m), AnyShape::D2(s)) => AnyFilter::D2(Arc::new(CbfOnH::new(
                m.ds.clone(),
                s.safety.clone(),
                settings,
            )?)),
            (AnyModel::D3(m), AnyShape::D3(s)) => AnyFilter::D3(Arc::new(CbfOnH::new(
                m.ds.clone(),
                s.safety.clone(),
                settings,
            )?)),
            _ => unreachable_dims()?,
        };
        Ok(sub!(PyCbfOnH, PyFilter { filter }))
    }
}

fn unreachable_dims() -> Result<AnyFilter> {
    Err(Failure::shape(
        "the DS and the obstacle have different dimensions",
    ))
}

/// No filter: the nominal f(x), u = 0 (h recorded against `obstacle`), the reference run.
#[pyclass(module = "dsreach", name = "Nominal", extends = PyFilter, frozen)]
pub struct PyNominal;

#[pymethods]
impl PyNominal {
    #[new]
    #[pyo3(signature = (ds, obstacle))]
    fn new(ds: PyRef<'_, PyDs>, obstacle: &Bound<'_, PyAny>) -> Result<PyClassInitializer<Self>> {
        let shape = obstacle_or_union(obstacle)?;
        dims(&ds.model, &shape)?;
        let filter = match (&ds.model, &shape) {
            (AnyModel::D2(m), AnyShape::D2(s)) => {
                AnyFilter::D2(Arc::new(Nominal::new(m.ds.clone(), s.safety.clone())))
            }
            (AnyModel::D3(m), AnyShape::D3(s)) => {
                AnyFilter::D3(Arc::new(Nominal::new(m.ds.clone(), s.safety.clone())))
            }
            _ => unreachable_dims()?,
        };
        Ok(sub!(PyNominal, PyFilter { filter }))
    }
}

fn modulation_list<const N: usize>(
    shapes: &[AnyShape],
    pick: impl Fn(&AnyShape) -> Option<Option<Arc<dyn Modulated<N>>>>,
) -> Result<Vec<Arc<dyn Modulated<N>>>> {
    shapes
        .iter()
        .map(|s| match pick(s) {
            Some(Some(m)) => Ok(m),
            Some(None) => Err(Failure::invalid(
                Class::Filter,
                "NoModulationGeometry",
                "modulation needs a Ball or a StarShape (a reference point and Gamma)",
            )),
            None => Err(Failure::shape("obstacles of different dimensions")),
        })
        .collect()
}

/// The modulation baseline (Sec. "Modulation"; Huber et al.): x_dot = M(x) f(x), M = E D E^-1
/// per obstacle (balls and star shapes), several by the Khansari-Zadeh and Billard product.
/// `tail_effect`: "unmodulated" (M = I while moving away, the paper's sentence and Table I's),
/// "present" or "removed" (the reference library's `tail_effect=True` / `False`).
#[pyclass(module = "dsreach", name = "ModulationFilter", extends = PyFilter, frozen)]
pub struct PyModulationFilter;

#[pymethods]
impl PyModulationFilter {
    #[new]
    #[pyo3(signature = (ds, obstacles, *, tail_effect = "unmodulated"))]
    fn new(
        ds: PyRef<'_, PyDs>,
        obstacles: &Bound<'_, PyAny>,
        tail_effect: &str,
    ) -> Result<PyClassInitializer<Self>> {
        let tail = match tail_effect {
            "unmodulated" => TailEffect::Unmodulated,
            "present" => TailEffect::Present,
            "removed" => TailEffect::Removed,
            other => {
                return Err(Failure::invalid(
                    Class::Filter,
                    "BadKeyword",
                    format!("tail_effect must be \"unmodulated\", \"present\" or \"removed\", found {other:?}"),
                ))
            }
        };
        let shapes = shape_list(obstacles)?;
        dims(&ds.model, &shapes[0])?;
        let settings = modulation_settings(tail);
        let filter = by_dim_filter(&ds.model, &shapes, settings)?;
        Ok(sub!(PyModulationFilter, PyFilter { filter }))
    }
}

fn by_dim_filter(
    model: &AnyModel,
    shapes: &[AnyShape],
    settings: ModulationSettings,
) -> Result<AnyFilter> {
    Ok(match model {
        AnyModel::D2(m) => {
            let list = modulation_list::<2>(shapes, |s| match s {
                AnyShape::D2(s) => Some(s.modulation.clone()),
                AnyShape::D3(_) => None,
            })?;
            AnyFilter::D2(Arc::new(ModulationFilter::new(
                m.ds.clone(),
                list,
                settings,
            )?))
        }
        AnyModel::D3(m) => {
            let list = modulation_list::<3>(shapes, |s| match s {
                AnyShape::D3(s) => Some(s.modulation.clone()),
                AnyShape::D2(_) => None,
            })?;
            AnyFilter::D3(Arc::new(ModulationFilter::new(
                m.ds.clone(),
                list,
                settings,
            )?))
        }
    })
}
