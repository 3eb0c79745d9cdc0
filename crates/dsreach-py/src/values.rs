//! The reachability value function V(x) = min over tau in [0, T(x)] of h(phi_tau(x))
//! (reach-value; paper, Eq. truncated-value): closed form, rollout, softmin, learned.

use crate::arrays::{self, States};
use crate::errors::{Class, Failure, Result};
use crate::models::sub;
use crate::models::{by_dim, AnyModel, FlowDs, GeneralDs, ModelN, PyDs};
use crate::shapes::{obstacle_or_union, AnyShape, ShapeN};
use geometry::SafetyFunction;
use nalgebra::SVector;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use pyo3::PyClassInitializer;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonCap, HorizonRule, LearnedValue,
    RolloutSettings, RolloutValue, SoftminSettings, SoftminValue, TimedSample, ValueFunction,
    ValueInputs, ValueSample,
};
use std::sync::Arc;

/// The safety function every value function is built on.
pub type Safety<const N: usize> = Arc<dyn SafetyFunction<N>>;

/// The value functions bound, for one dimension.
pub enum ValueKind<const N: usize> {
    /// Closed-form flow (Sec. "Analytical DS").
    ClosedForm(ClosedFormValue<FlowDs<N>, Safety<N>>),
    /// Dormand-Prince rollout with the variational equation (any DS).
    Rollout(RolloutValue<GeneralDs<N>, Safety<N>>),
    /// The SE(3) section's softmin with its sampling gap (closed-form flow).
    Softmin(SoftminValue<FlowDs<N>, Safety<N>>),
    /// The regressed V_theta of the Neural ODE section.
    Learned(LearnedValue<N>),
}

/// A value function of dimension N with the DS and the safety function a filter takes from it.
#[derive(Clone)]
pub struct ValueN<const N: usize> {
    kind: Arc<ValueKind<N>>,
    ds: GeneralDs<N>,
    safety: Safety<N>,
}

impl<const N: usize> ValueFunction<N> for ValueN<N> {
    fn evaluate(
        &self,
        x: &SVector<f64, N>,
    ) -> std::result::Result<ValueSample<N>, reach_value::Error> {
        match &*self.kind {
            ValueKind::ClosedForm(v) => v.evaluate(x),
            ValueKind::Rollout(v) => v.evaluate(x),
            ValueKind::Softmin(v) => v.evaluate(x),
            ValueKind::Learned(v) => v.evaluate(x),
        }
    }
    fn evaluate_timed(
        &self,
        x: &SVector<f64, N>,
    ) -> std::result::Result<TimedSample<N>, reach_value::Error> {
        match &*self.kind {
            ValueKind::ClosedForm(v) => v.evaluate_timed(x),
            ValueKind::Rollout(v) => v.evaluate_timed(x),
            ValueKind::Softmin(v) => v.evaluate_timed(x),
            ValueKind::Learned(v) => v.evaluate_timed(x),
        }
    }
}

impl<const N: usize> ValueN<N> {
    /// The DS (shared).
    pub fn ds_clone(&self) -> GeneralDs<N> {
        self.ds.clone()
    }
    /// The safety function (shared).
    pub fn safety_clone(&self) -> Safety<N> {
        self.safety.clone()
    }
}

impl<const N: usize> ValueInputs<N> for ValueN<N> {
    type Ds = GeneralDs<N>;
    type Safety = Safety<N>;
    fn ds(&self) -> &GeneralDs<N> {
        &self.ds
    }
    fn safety(&self) -> &Safety<N> {
        &self.safety
    }
}

/// A value function in one of the bound dimensions.
#[derive(Clone)]
pub enum AnyValue {
    /// Planar.
    D2(ValueN<2>),
    /// Spatial.
    D3(ValueN<3>),
}

impl AnyValue {
    /// N.
    pub fn dim(&self) -> usize {
        match self {
            AnyValue::D2(_) => 2,
            AnyValue::D3(_) => 3,
        }
    }
}

/// The truncation horizon (Assumption 2): eta (m) and the rule, the time-consistent
/// Lyapunov-level one (default) or the paper's Eq. (tfin).
pub fn horizon(eta: f64, paper_horizon: bool) -> Horizon {
    let h = Horizon::default().with_eta(eta);
    if paper_horizon {
        h.with_rule(HorizonRule::PaperTfin)
    } else {
        h
    }
}

fn cap_of(cap: bool) -> HorizonCap {
    if cap {
        HorizonCap::EtaBall
    } else {
        HorizonCap::Off
    }
}

/// `ClosedFormValue`'s settings from the keywords (the rest at their defaults).
pub fn closed_form_settings(
    horizon: Horizon,
    cap: bool,
    value_tolerance: f64,
) -> ClosedFormSettings {
    ClosedFormSettings::default()
        .with_horizon(horizon)
        .with_cap(cap_of(cap))
        .with_value_tolerance(value_tolerance)
}

/// `RolloutValue`'s settings from the keywords (the rest at their defaults).
pub fn rollout_settings(
    horizon: Horizon,
    cap: bool,
    value_tolerance: f64,
    relative_tolerance: f64,
    absolute_tolerance: f64,
    max_steps: usize,
) -> RolloutSettings {
    RolloutSettings::default()
        .with_horizon(horizon)
        .with_cap(cap_of(cap))
        .with_value_tolerance(value_tolerance)
        .with_relative_tolerance(relative_tolerance)
        .with_absolute_tolerance(absolute_tolerance)
        .with_max_steps(max_steps)
}

/// `SoftminValue`'s settings.
pub fn softmin_settings(horizon: Horizon, samples: usize, sharpness: f64) -> SoftminSettings {
    SoftminSettings::default()
        .with_horizon(horizon)
        .with_samples(samples)
        .with_sharpness(sharpness)
}

/// How a value function is built, for either dimension.
enum Method {
    ClosedForm(ClosedFormSettings),
    Rollout(RolloutSettings),
    Softmin(SoftminSettings),
}

fn no_flow() -> Failure {
    Failure::invalid(
        Class::Value,
        "NoClosedForm",
        "this DS has no closed-form flow: use RolloutValue (method=\"rollout\")",
    )
}

fn build_n<const N: usize>(m: &ModelN<N>, s: &ShapeN<N>, method: &Method) -> Result<ValueN<N>> {
    let safety = s.safety.clone();
    let kind = match method {
        Method::ClosedForm(settings) => {
            let flow = m.flow.clone().ok_or_else(no_flow)?;
            ValueKind::ClosedForm(ClosedFormValue::new(flow, safety.clone(), *settings)?)
        }
        Method::Rollout(settings) => {
            ValueKind::Rollout(RolloutValue::new(m.ds.clone(), safety.clone(), *settings)?)
        }
        Method::Softmin(settings) => {
            let flow = m.flow.clone().ok_or_else(no_flow)?;
            ValueKind::Softmin(SoftminValue::new(flow, safety.clone(), *settings)?)
        }
    };
    Ok(ValueN {
        kind: Arc::new(kind),
        ds: m.ds.clone(),
        safety,
    })
}

fn build(model: &AnyModel, shape: &AnyShape, method: &Method) -> Result<AnyValue> {
    match (model, shape) {
        (AnyModel::D2(m), AnyShape::D2(s)) => Ok(AnyValue::D2(build_n(m, s, method)?)),
        (AnyModel::D3(m), AnyShape::D3(s)) => Ok(AnyValue::D3(build_n(m, s, method)?)),
        _ => Err(Failure::shape(format!(
            "the DS has dimension {} and the obstacle {}",
            model.dim(),
            shape.dim()
        ))),
    }
}

/// What a batch does with a state that cannot be certified.
#[derive(Clone, Copy)]
pub enum OnError {
    /// Raise `ValueFunctionError` naming the row.
    Raise,
    /// Store NaN (V, grad V and tau*), which never reads as safe (NaN >= 0 is false).
    Nan,
}

/// Parses `on_error`.
pub fn on_error(text: &str) -> Result<OnError> {
    match text {
        "raise" => Ok(OnError::Raise),
        "nan" => Ok(OnError::Nan),
        other => Err(Failure::invalid(
            Class::Value,
            "BadKeyword",
            format!("on_error must be \"raise\" or \"nan\", found {other:?}"),
        )),
    }
}

/// V, grad V and tau* of every state, row-major.
struct Samples {
    values: Vec<f64>,
    gradients: Vec<f64>,
    times: Vec<f64>,
}

fn evaluate_all<const N: usize>(v: &ValueN<N>, s: &States, policy: OnError) -> Result<Samples> {
    let mut out = Samples {
        values: Vec::with_capacity(s.rows),
        gradients: Vec::with_capacity(s.rows * N),
        times: Vec::with_capacity(s.rows),
    };
    for i in 0..s.rows {
        match v.evaluate(&s.state::<N>(i)) {
            Ok(sample) => {
                out.values.push(sample.value);
                out.gradients.extend_from_slice(sample.gradient.as_slice());
                out.times.push(sample.minimiser.time);
            }
            Err(e) => match policy {
                OnError::Nan => {
                    out.values.push(f64::NAN);
                    out.gradients.extend_from_slice(&[f64::NAN; N]);
                    out.times.push(f64::NAN);
                }
                OnError::Raise if s.batch => {
                    return Err(Failure::from(e).context(format!("state {i}")))
                }
                OnError::Raise => return Err(e.into()),
            },
        }
    }
    Ok(out)
}

/// Evaluates `value` at `x` (one state or a batch) and returns the Python tuple (V, grad V, tau*).
pub fn evaluate_py<'py>(
    py: Python<'py>,
    value: &AnyValue,
    x: &Bound<'py, PyAny>,
    policy: OnError,
) -> Result<Bound<'py, PyTuple>> {
    let n = value.dim();
    let s = arrays::states(x, n, "x")?;
    let (rows, batch) = (s.rows, s.batch);
    let out = match value {
        AnyValue::D2(v) => {
            let v = v.clone();
            py.detach(move || evaluate_all(&v, &s, policy))?
        }
        AnyValue::D3(v) => {
            let v = v.clone();
            py.detach(move || evaluate_all(&v, &s, policy))?
        }
    };
    let shaped = crate::models::shaped;
    Ok(PyTuple::new(
        py,
        [
            shaped(py, out.values, rows, batch, &[])?,
            shaped(py, out.gradients, rows, batch, &[n])?,
            shaped(py, out.times, rows, batch, &[])?,
        ],
    )?)
}

fn kind_name(kind: reach_value::MinimiserKind) -> &'static str {
    use reach_value::MinimiserKind as K;
    match kind {
        K::Start => "start",
        K::Interior => "interior",
        K::HorizonEnd => "horizon_end",
        K::Capped => "capped",
        K::Learned => "learned",
        K::Bound => "bound",
    }
}

/// Runs `$body` with `$v` bound to the `ValueN<N>` of either dimension.
macro_rules! by_value {
    ($e:expr, $v:ident => $body:expr) => {
        match $e {
            $crate::values::AnyValue::D2($v) => $body,
            $crate::values::AnyValue::D3($v) => $body,
        }
    };
}

/// A reachability value function V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) (Eq.
/// truncated-value; capped at h_eta by default), whose super-level set {V >= 0} is the maximal
/// forward-invariant subset of {h >= 0} (Proposition 1). Built by `ClosedFormValue`,
/// `RolloutValue`, `SoftminValue` or `LearnedValue`.
#[pyclass(module = "dsreach", name = "ValueFunction", subclass, frozen)]
pub struct PyValue {
    pub(crate) value: AnyValue,
}

#[pymethods]
impl PyValue {
    /// The state dimension N.
    #[getter]
    fn dim(&self) -> usize {
        self.value.dim()
    }

    /// (V, grad V, tau*) at x: floats and (N,) for one state; (n,), (n, N), (n,) for a batch
    /// (n, N). grad V is exact (with the horizon-end term), tau* the minimiser time in s (NaN
    /// for a learned V). A state that cannot be certified (NaN, too far, failed rollout) raises
    /// `ValueFunctionError`; with `on_error="nan"` its row is NaN instead, which never reads as
    /// safe.
    #[pyo3(signature = (x, on_error = "raise"))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        on_error: &str,
    ) -> Result<Bound<'py, PyTuple>> {
        evaluate_py(py, &self.value, x, crate::values::on_error(on_error)?)
    }

    /// Everything about V at one state x (N,): `value`, `gradient`, `time` (tau*), `kind` of
    /// the minimiser ("start", "interior", "horizon_end", "capped", "learned", "bound": a
    /// certified lower bound), `tie`, `head_on` and `horizon` T(x) (s).
    fn details<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        by_value!(&self.value, v => {
            let x = arrays::vector(x, "x")?;
            let vf = v.clone();
            let s = py.detach(move || vf.evaluate(&x))?;
            d.set_item("value", s.value)?;
            d.set_item("gradient", arrays::vector_out(py, &s.gradient)?)?;
            d.set_item("time", s.minimiser.time)?;
            d.set_item("kind", kind_name(s.minimiser.kind))?;
            d.set_item("tie", s.minimiser.tie)?;
            d.set_item("head_on", s.minimiser.head_on)?;
            d.set_item("horizon", s.horizon)?;
        });
        Ok(d)
    }

    /// Like `evaluate` at one state; V only.
    fn __call__(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> Result<f64> {
        by_value!(&self.value, v => {
            let x = arrays::vector(x, "x")?;
            let vf = v.clone();
            Ok(py.detach(move || vf.evaluate(&x))?.value)
        })
    }
}

/// V for a DS with a closed-form flow (linear, spiral; Sec. "Analytical DS"), by the certified
/// minimum search (no minimum deeper than `value_tolerance` missed). `obstacle`: an Obstacle or a
/// list of them (their union). `eta` (m): the terminal ball; `cap`: the h_eta cap;
/// `paper_horizon`: Eq. (tfin) instead of the time-consistent Lyapunov-level horizon.
#[pyclass(module = "dsreach", name = "ClosedFormValue", extends = PyValue, frozen)]
pub struct PyClosedFormValue;

#[pymethods]
impl PyClosedFormValue {
    #[new]
    #[pyo3(signature = (ds, obstacle, *, eta = 0.01, cap = true, paper_horizon = false, value_tolerance = 1e-7))]
    fn new(
        ds: PyRef<'_, PyDs>,
        obstacle: &Bound<'_, PyAny>,
        eta: f64,
        cap: bool,
        paper_horizon: bool,
        value_tolerance: f64,
    ) -> Result<PyClassInitializer<Self>> {
        let method = Method::ClosedForm(closed_form_settings(
            horizon(eta, paper_horizon),
            cap,
            value_tolerance,
        ));
        let value = build(&ds.model, &obstacle_or_union(obstacle)?, &method)?;
        Ok(sub!(PyClosedFormValue, PyValue { value }))
    }
}

/// V for any DS (LPV-DS, Neural ODE, ...) by adaptive Dormand-Prince 5(4) with dense output and
/// the variational equation dS/dt = J_f S for grad V (Secs. "LPV-DS", "Neural ODE"). Keywords
/// as `ClosedFormValue`, plus the integration tolerances and the step limit.
#[pyclass(module = "dsreach", name = "RolloutValue", extends = PyValue, frozen)]
pub struct PyRolloutValue;

#[pymethods]
impl PyRolloutValue {
    #[new]
    #[pyo3(signature = (ds, obstacle, *, eta = 0.01, cap = true, paper_horizon = false, value_tolerance = 1e-7, relative_tolerance = 1e-8, absolute_tolerance = 1e-10, max_steps = 100_000))]
    fn new(
        ds: PyRef<'_, PyDs>,
        obstacle: &Bound<'_, PyAny>,
        eta: f64,
        cap: bool,
        paper_horizon: bool,
        value_tolerance: f64,
        relative_tolerance: f64,
        absolute_tolerance: f64,
        max_steps: usize,
    ) -> Result<PyClassInitializer<Self>> {
        let method = Method::Rollout(rollout_settings(
            horizon(eta, paper_horizon),
            cap,
            value_tolerance,
            relative_tolerance,
            absolute_tolerance,
            max_steps,
        ));
        let value = build(&ds.model, &obstacle_or_union(obstacle)?, &method)?;
        Ok(sub!(PyRolloutValue, PyValue { value }))
    }
}

/// The softmin value of the SE(3) section, made sound: -(1/beta) ln sum_k exp(-beta d_k) minus
/// the sampling gap, over `samples` points of the closed-form rollout with `sharpness` beta
/// (1/m); it lies below the rollout minimum (docs/math.md, "Softmin sampling gap").
#[pyclass(module = "dsreach", name = "SoftminValue", extends = PyValue, frozen)]
pub struct PySoftminValue;

#[pymethods]
impl PySoftminValue {
    #[new]
    #[pyo3(signature = (ds, obstacle, samples, sharpness, *, eta = 0.01, paper_horizon = false))]
    fn new(
        ds: PyRef<'_, PyDs>,
        obstacle: &Bound<'_, PyAny>,
        samples: usize,
        sharpness: f64,
        eta: f64,
        paper_horizon: bool,
    ) -> Result<PyClassInitializer<Self>> {
        let method = Method::Softmin(softmin_settings(
            horizon(eta, paper_horizon),
            samples,
            sharpness,
        ));
        let value = build(&ds.model, &obstacle_or_union(obstacle)?, &method)?;
        Ok(sub!(PySoftminValue, PyValue { value }))
    }
}

/// V_theta, the value network of the Neural ODE section (an approximation, with no invariance
/// guarantee), from its weights JSON (schema `ds_models::neural::ValueNetworkParameters`); `ds`
/// and `obstacle` are those a filter built on it uses for f and h.
#[pyclass(module = "dsreach", name = "LearnedValue", extends = PyValue, frozen)]
pub struct PyLearnedValue;

fn learned_n<const N: usize>(
    parameters: ds_models::neural::ValueNetworkParameters,
    m: &ModelN<N>,
    s: &ShapeN<N>,
) -> Result<ValueN<N>> {
    let network = ds_models::neural::ValueNetwork::<N>::new(parameters)?;
    Ok(ValueN {
        kind: Arc::new(ValueKind::Learned(LearnedValue::new(network))),
        ds: m.ds.clone(),
        safety: s.safety.clone(),
    })
}

#[pymethods]
impl PyLearnedValue {
    #[new]
    #[pyo3(signature = (weights_json, ds, obstacle))]
    fn new(
        weights_json: &str,
        ds: PyRef<'_, PyDs>,
        obstacle: &Bound<'_, PyAny>,
    ) -> Result<PyClassInitializer<Self>> {
        let parameters: ds_models::neural::ValueNetworkParameters =
            serde_json::from_str(weights_json).map_err(|e| {
                Failure::invalid(Class::Model, "Json", format!("value network JSON: {e}"))
            })?;
        let value = match (&ds.model, &obstacle_or_union(obstacle)?) {
            (AnyModel::D2(m), AnyShape::D2(s)) => AnyValue::D2(learned_n(parameters, m, s)?),
            (AnyModel::D3(m), AnyShape::D3(s)) => AnyValue::D3(learned_n(parameters, m, s)?),
            (m, s) => {
                return Err(Failure::shape(format!(
                    "the DS has dimension {} and the obstacle {}",
                    m.dim(),
                    s.dim()
                )))
            }
        };
        Ok(sub!(PyLearnedValue, PyValue { value }))
    }
}

/// (V, grad V, tau*) of `ds` around `obstacles` (an Obstacle or a list: their union) at x, with a
/// value function built for this call: `method` "closed_form", "rollout", "softmin" (needs
/// `samples` and `sharpness`) or "auto" (closed form where the DS has a closed-form flow, else
/// rollout). For many calls build the value function once (`ClosedFormValue`, ...).
#[pyfunction]
#[pyo3(signature = (ds, obstacles, x, *, method = "auto", eta = 0.01, samples = None, sharpness = None, on_error = "raise"))]
pub fn value<'py>(
    py: Python<'py>,
    ds: PyRef<'py, PyDs>,
    obstacles: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    method: &str,
    eta: f64,
    samples: Option<usize>,
    sharpness: Option<f64>,
    on_error: &str,
) -> Result<Bound<'py, PyTuple>> {
    let h = horizon(eta, false);
    let has_flow = by_dim!(&ds.model, m => m.flow.is_some());
    let method = match method {
        "auto" if has_flow => Method::ClosedForm(closed_form_settings(h, true, 1e-7)),
        "closed_form" => Method::ClosedForm(closed_form_settings(h, true, 1e-7)),
        "auto" | "rollout" => Method::Rollout(rollout_settings(h, true, 1e-7, 1e-8, 1e-10, 100_000)),
        "softmin" => {
            let (Some(samples), Some(sharpness)) = (samples, sharpness) else {
                return Err(Failure::invalid(
                    Class::Value,
                    "BadKeyword",
                    "method=\"softmin\" needs samples and sharpness",
                ));
            };
            Method::Softmin(softmin_settings(h, samples, sharpness))
        }
        other => {
            return Err(Failure::invalid(
                Class::Value,
                "BadKeyword",
                format!("method must be \"auto\", \"closed_form\", \"rollout\" or \"softmin\", found {other:?}"),
            ))
        }
    };
    let value = build(&ds.model, &obstacle_or_union(obstacles)?, &method)?;
    evaluate_py(py, &value, x, crate::values::on_error(on_error)?)
}

/// The largest `nx` and `ny` of `value_grid`.
pub const MAX_GRID_NODES: usize = 4096;

/// V over a 2-D grid (the landscape of the paper's figures), evaluated in parallel with the GIL
/// released: `x_range` = (x_min, x_max), `y_range` = (y_min, y_max), `nx` by `ny` nodes (2 to
/// 4096 each). Returns (xs (nx,), ys (ny,), V (ny, nx)) with V[j, i] at (xs[i], ys[j]); NaN
/// where a node cannot be certified (never read as safe).
#[pyfunction]
#[pyo3(signature = (value, x_range, y_range, nx, ny))]
pub fn value_grid<'py>(
    py: Python<'py>,
    value: PyRef<'py, PyValue>,
    x_range: (f64, f64),
    y_range: (f64, f64),
    nx: usize,
    ny: usize,
) -> Result<Bound<'py, PyTuple>> {
    let AnyValue::D2(v) = &value.value else {
        return Err(Failure::shape("value_grid needs a 2-D value function"));
    };
    for (what, n) in [("nx", nx), ("ny", ny)] {
        if !(2..=MAX_GRID_NODES).contains(&n) {
            return Err(Failure::invalid(
                Class::Value,
                "OutOfRange",
                format!("{what} = {n} is outside [2, {MAX_GRID_NODES}]"),
            ));
        }
    }
    for (what, (lo, hi)) in [("x_range", x_range), ("y_range", y_range)] {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Failure::invalid(
                Class::Value,
                "BadRange",
                format!("{what} must be finite with min < max, found ({lo}, {hi})"),
            ));
        }
    }
    let grid = reach_value::Grid {
        x_min: x_range.0,
        x_max: x_range.1,
        y_min: y_range.0,
        y_max: y_range.1,
        nx,
        ny,
    };
    let v = v.clone();
    let landscape = py.detach(move || reach_value::landscape(&v, &grid));
    let xs: Vec<f64> = (0..nx).map(|i| grid.node(i, 0).x).collect();
    let ys: Vec<f64> = (0..ny).map(|j| grid.node(0, j).y).collect();
    Ok(PyTuple::new(
        py,
        [
            arrays::output(py, xs, &[nx])?,
            arrays::output(py, ys, &[ny])?,
            arrays::output(py, landscape.values, &[ny, nx])?,
        ],
    )?)
}
