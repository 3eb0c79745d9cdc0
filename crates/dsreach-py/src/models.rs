//! The DS policies x_dot = f(x) (ds-models): linear, spiral, LPV-DS, stable Neural ODE.

use crate::arrays::{self, matrix_out, output, push_rows, vector_out, States};
use crate::errors::{Class, Failure, Result};
use ds_models::{
    DynamicalSystem, Flow, FlowWindow, RolloutOrigin, RolloutPoint, StabilityCertificate,
};
use nalgebra::{SMatrix, SVector};
use pyo3::prelude::*;
use pyo3::PyClassInitializer;
use std::ops::ControlFlow;
use std::sync::Arc;

/// Any DS of dimension N, shared by the value functions and filters built on it.
#[derive(Clone)]
pub struct GeneralDs<const N: usize>(pub Arc<dyn DynamicalSystem<N>>);

/// A DS of dimension N whose flow is known in closed form (linear, spiral).
#[derive(Clone)]
pub struct FlowDs<const N: usize>(pub Arc<dyn Flow<N>>);

impl<const N: usize> DynamicalSystem<N> for GeneralDs<N> {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.0.velocity(x)
    }
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.0.jacobian(x)
    }
    fn attractor(&self) -> &SVector<f64, N> {
        self.0.attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        self.0.certificate()
    }
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        self.0.velocity_and_jacobian(x)
    }
}

impl<const N: usize> DynamicalSystem<N> for FlowDs<N> {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.0.velocity(x)
    }
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.0.jacobian(x)
    }
    fn attractor(&self) -> &SVector<f64, N> {
        self.0.attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        self.0.certificate()
    }
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        self.0.velocity_and_jacobian(x)
    }
}

impl<const N: usize> Flow<N> for FlowDs<N> {
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
        self.0.flow(x, tau)
    }
    fn sensitivity(&self, x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N> {
        self.0.sensitivity(x, tau)
    }
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        self.0.flow_and_sensitivity(x, tau)
    }
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow {
        self.0.window(y, width)
    }
    fn time_scale(&self) -> f64 {
        self.0.time_scale()
    }
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        self.0.sample_flow(x, step, count, visit)
    }
    fn rollout_origin(&self, x: &SVector<f64, N>, jacobian: bool) -> RolloutOrigin<N> {
        self.0.rollout_origin(x, jacobian)
    }
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<N>,
        from: &RolloutPoint<N>,
        tau: f64,
    ) -> RolloutPoint<N> {
        self.0.rollout_point(origin, from, tau)
    }
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
        width: f64,
    ) -> FlowWindow {
        self.0.rollout_window(origin, point, width)
    }
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
    ) -> SMatrix<f64, N, N> {
        self.0.rollout_sensitivity(origin, point)
    }
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<N>) -> ControlFlow<()>,
    ) {
        self.0.sample_rollout(origin, step, count, visit)
    }
    fn rollout_lyapunov(
        &self,
        origin: &RolloutOrigin<N>,
        tau: f64,
        state: &SVector<f64, N>,
    ) -> f64 {
        self.0.rollout_lyapunov(origin, tau, state)
    }
    fn rollout_future_radius(&self, origin: &RolloutOrigin<N>, point: &RolloutPoint<N>) -> f64 {
        self.0.rollout_future_radius(origin, point)
    }
}

/// A DS of dimension N: the general view, and the closed-form flow where there is one.
#[derive(Clone)]
pub struct ModelN<const N: usize> {
    /// f, J_f, x*, the certificate.
    pub ds: GeneralDs<N>,
    /// The closed-form flow (linear, spiral), if any.
    pub flow: Option<FlowDs<N>>,
}

impl<const N: usize> ModelN<N> {
    fn with_flow<D: Flow<N> + 'static>(d: D) -> Self {
        let shared = Arc::new(d);
        ModelN {
            ds: GeneralDs(shared.clone()),
            flow: Some(FlowDs(shared)),
        }
    }
    fn general<D: DynamicalSystem<N> + 'static>(d: D) -> Self {
        ModelN {
            ds: GeneralDs(Arc::new(d)),
            flow: None,
        }
    }
}

/// A DS in one of the bound dimensions.
#[derive(Clone)]
pub enum AnyModel {
    /// Planar.
    D2(ModelN<2>),
    /// Spatial.
    D3(ModelN<3>),
}

/// Runs `$body` with `$m` bound to the `ModelN<N>` of either dimension.
macro_rules! by_dim {
    ($e:expr, $m:ident => $body:expr) => {
        match $e {
            $crate::models::AnyModel::D2($m) => $body,
            $crate::models::AnyModel::D3($m) => $body,
        }
    };
}
pub(crate) use by_dim;

impl AnyModel {
    /// N.
    pub fn dim(&self) -> usize {
        match self {
            AnyModel::D2(_) => 2,
            AnyModel::D3(_) => 3,
        }
    }
}

fn velocities<const N: usize>(ds: &GeneralDs<N>, s: &States) -> Vec<f64> {
    let mut out = Vec::with_capacity(s.rows * N);
    for i in 0..s.rows {
        out.extend_from_slice(ds.velocity(&s.state::<N>(i)).as_slice());
    }
    out
}

fn jacobians<const N: usize>(ds: &GeneralDs<N>, s: &States) -> Vec<f64> {
    let mut out = Vec::with_capacity(s.rows * N * N);
    for i in 0..s.rows {
        push_rows(&mut out, &ds.jacobian(&s.state::<N>(i)));
    }
    out
}

fn lyapunov_values<const N: usize>(ds: &GeneralDs<N>, s: &States) -> Vec<f64> {
    (0..s.rows)
        .map(|i| ds.certificate().lyapunov(&s.state::<N>(i)))
        .collect()
}

/// A stable DS x_dot = f(x) with attractor x* and a checked stability certificate
/// (paper, Sec. "Dynamical Systems", Eq. stability). Built by `LinearDs`, `SpiralDs`, `LpvDs` or
/// `StableNode`; this is their common interface.
#[pyclass(module = "dsreach", name = "DynamicalSystem", subclass, frozen)]
pub struct PyDs {
    pub(crate) model: AnyModel,
    label: String,
}

impl PyDs {
    fn new(model: AnyModel, label: String) -> Self {
        PyDs { model, label }
    }
}

#[pymethods]
impl PyDs {
    /// The state dimension N (2 or 3).
    #[getter]
    fn dim(&self) -> usize {
        self.model.dim()
    }

    /// The attractor x* (Assumption 1), shape (N,).
    #[getter]
    fn attractor<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyAny>> {
        by_dim!(&self.model, m => vector_out(py, m.ds.attractor()))
    }

    /// alpha_L: the certified exponential decay rate of V_L (Eq. stability), 1/s.
    #[getter]
    fn decay_rate(&self) -> f64 {
        by_dim!(&self.model, m => m.ds.certificate().decay_rate())
    }

    /// Whether the flow phi_tau(x) is known in closed form (Sec. "Analytical DS"), so that
    /// `ClosedFormValue` and `SoftminValue` apply.
    #[getter]
    fn has_closed_form(&self) -> bool {
        by_dim!(&self.model, m => m.flow.is_some())
    }

    /// f(x), the nominal velocity (m/s): x of shape (N,) gives (N,), a batch (n, N) gives (n, N).
    /// NaN where it cannot be computed (a non-finite state).
    fn f<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyAny>> {
        by_dim!(&self.model, m => {
            let ds = m.ds.clone();
            let s = arrays::states(x, self.model.dim(), "x")?;
            let (rows, batch) = (s.rows, s.batch);
            let out = py.detach(move || velocities(&ds, &s));
            shaped(py, out, rows, batch, &[self.model.dim()])
        })
    }

    /// J_f(x) = df/dx (1/s): x of shape (N,) gives (N, N), a batch (n, N) gives (n, N, N).
    fn jacobian<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyAny>> {
        let n = self.model.dim();
        by_dim!(&self.model, m => {
            let ds = m.ds.clone();
            let s = arrays::states(x, n, "x")?;
            let (rows, batch) = (s.rows, s.batch);
            let out = py.detach(move || jacobians(&ds, &s));
            shaped(py, out, rows, batch, &[n, n])
        })
    }

    /// V_L(x), the certificate's Lyapunov function (Eq. stability): a float for one state, an
    /// array (n,) for a batch.
    fn lyapunov<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> Result<Bound<'py, PyAny>> {
        by_dim!(&self.model, m => {
            let ds = m.ds.clone();
            let s = arrays::states(x, self.model.dim(), "x")?;
            let (rows, batch) = (s.rows, s.batch);
            let out = py.detach(move || lyapunov_values(&ds, &s));
            shaped(py, out, rows, batch, &[])
        })
    }

    /// phi_tau(x), the closed-form flow (Sec. "Analytical DS"), for a DS that has one; tau in s.
    fn flow<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        tau: f64,
    ) -> Result<Bound<'py, PyAny>> {
        by_dim!(&self.model, m => {
            let Some(flow) = m.flow.clone() else {
                return Err(Failure::invalid(
                    Class::Model,
                    "NoClosedForm",
                    format!("{} has no closed-form flow", self.label),
                ));
            };
            let x = arrays::vector(x, "x")?;
            vector_out(py, &flow.flow(&x, tau))
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "{} (N = {}, alpha_L = {:.6} 1/s)",
            self.label,
            self.model.dim(),
            self.decay_rate()
        )
    }
}

/// The initializer of a subclass instance over its base: `sub!(subclass, base)`.
macro_rules! sub {
    ($s:expr, $b:expr $(,)?) => {
        pyo3::PyClassInitializer::from($b).add_subclass($s)
    };
}
pub(crate) use sub;

/// One result per state: a 1-D input gives `item`'s shape, a batch `(rows, *item)`; a scalar
/// item of a single state is returned as a Python float.
pub fn shaped<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    rows: usize,
    batch: bool,
    item: &[usize],
) -> Result<Bound<'py, PyAny>> {
    if !batch && item.is_empty() {
        return Ok(pyo3::types::PyFloat::new(py, data[0]).into_any());
    }
    let mut shape = Vec::with_capacity(item.len() + 1);
    if batch {
        shape.push(rows);
    }
    shape.extend_from_slice(item);
    if shape.is_empty() {
        shape.push(data.len());
    }
    output(py, data, &shape)
}

fn dim_of(what: &str, n: usize) -> Result<usize> {
    match n {
        2 | 3 => Ok(n),
        _ => Err(Failure::shape(format!(
            "{what} has dimension {n}; dsreach binds N = 2 and N = 3"
        ))),
    }
}

/// x_dot = A (x - x*) for a Hurwitz A (any, also non-normal), certificate from the Lyapunov
/// equation (Sec. "Analytical DS"). `a`: (N, N) in 1/s, `attractor`: (N,).
#[pyclass(module = "dsreach", extends = PyDs, frozen)]
pub struct LinearDs;

#[pymethods]
impl LinearDs {
    #[new]
    #[pyo3(signature = (a, attractor))]
    fn new(a: &Bound<'_, PyAny>, attractor: &Bound<'_, PyAny>) -> Result<PyClassInitializer<Self>> {
        let x = arrays::point(attractor, "attractor")?;
        let model = match dim_of("attractor", x.len())? {
            2 => AnyModel::D2(ModelN::with_flow(ds_models::LinearDs::new(
                arrays::matrix::<2>(a, "A")?,
                SVector::from_column_slice(&x),
            )?)),
            _ => AnyModel::D3(ModelN::with_flow(ds_models::LinearDs::new(
                arrays::matrix::<3>(a, "A")?,
                SVector::from_column_slice(&x),
            )?)),
        };
        Ok(sub!(LinearDs, PyDs::new(model, "LinearDs".into())))
    }

    /// A, shape (N, N).
    #[getter]
    fn a<'py>(slf: PyRef<'py, Self>, py: Python<'py>) -> Result<Bound<'py, PyAny>> {
        by_dim!(&slf.as_super().model, m => {
            let x = m.ds.attractor();
            matrix_out(py, &m.ds.jacobian(x))
        })
    }
}

/// The planar spiral x_dot = A (x - x*) with eigenvalues -sigma +- i omega (Sec. "Analytical
/// DS"): `decay_rate` sigma > 0 (1/s), `angular_rate` omega (rad/s), certificate P = I.
#[pyclass(module = "dsreach", extends = PyDs, frozen)]
pub struct SpiralDs;

/// The spiral's settings, built in one place.
pub fn spiral_settings(
    decay_rate: f64,
    angular_rate: f64,
    attractor: SVector<f64, 2>,
) -> ds_models::SpiralSettings {
    ds_models::SpiralSettings::default()
        .with_decay_rate(decay_rate)
        .with_angular_rate(angular_rate)
        .with_attractor(attractor)
}

#[pymethods]
impl SpiralDs {
    #[new]
    #[pyo3(signature = (decay_rate, angular_rate, attractor = None))]
    fn new(
        decay_rate: f64,
        angular_rate: f64,
        attractor: Option<&Bound<'_, PyAny>>,
    ) -> Result<PyClassInitializer<Self>> {
        let x = match attractor {
            Some(a) => arrays::vector::<2>(a, "attractor")?,
            None => SVector::zeros(),
        };
        let ds = ds_models::SpiralDs::new(spiral_settings(decay_rate, angular_rate, x))?;
        Ok(sub!(
            SpiralDs,
            PyDs::new(AnyModel::D2(ModelN::with_flow(ds)), "SpiralDs".into()),
        ))
    }
}

/// The LPV-DS x_dot = sum_k gamma_k(x) A_k (x - x*) (Sec. "LPV-DS"), gamma_k the GMM posteriors,
/// certified on construction by V_L = (x - x*)^T P (x - x*) (every A_k^T P + P A_k negative
/// definite). From arrays, from our JSON (`from_json`, schema `ds_models::LpvDsParameters`), or
/// from the Python `lpvds` package's output (`from_lpvds_json`).
#[pyclass(module = "dsreach", extends = PyDs, frozen)]
pub struct LpvDs {
    json: String,
    components: usize,
}

fn lpv_parts<const N: usize>(
    priors: &Bound<'_, PyAny>,
    means: &Bound<'_, PyAny>,
    covariances: &Bound<'_, PyAny>,
    matrices: &Bound<'_, PyAny>,
    attractor: &Bound<'_, PyAny>,
    lyapunov_matrix: &Bound<'_, PyAny>,
) -> Result<ds_models::LpvDsParameters<N>> {
    let priors = arrays::array(priors, "priors")?;
    let k = match priors.shape.as_slice() {
        [k] => *k,
        _ => return Err(Failure::shape("priors must have shape (K,)")),
    };
    let stack = |obj: &Bound<'_, PyAny>, what: &str| -> Result<Vec<SMatrix<f64, N, N>>> {
        Ok(arrays::exact(obj, &[k, N, N], what)?
            .chunks_exact(N * N)
            .map(SMatrix::from_row_slice)
            .collect())
    };
    Ok(ds_models::LpvDsParameters {
        priors: priors.data,
        means: arrays::exact(means, &[k, N], "means")?
            .chunks_exact(N)
            .map(SVector::from_column_slice)
            .collect(),
        covariances: stack(covariances, "covariances")?,
        matrices: stack(matrices, "matrices")?,
        attractor: arrays::vector::<N>(attractor, "attractor")?,
        lyapunov_matrix: arrays::matrix::<N>(lyapunov_matrix, "lyapunov_matrix")?,
    })
}

fn json_error(e: serde_json::Error) -> Failure {
    Failure::invalid(Class::Model, "Json", format!("model JSON: {e}"))
}

impl LpvDs {
    /// The Python object of a certified LPV-DS.
    pub fn build<const N: usize>(
        parameters: ds_models::LpvDsParameters<N>,
    ) -> Result<PyClassInitializer<Self>>
    where
        ModelN<N>: Into<AnyModel>,
    {
        let json = serde_json::to_string_pretty(&parameters).map_err(json_error)?;
        let ds = ds_models::LpvDs::new(parameters)?;
        let components = ds.components();
        Ok(sub!(
            LpvDs { json, components },
            PyDs::new(ModelN::general(ds).into(), "LpvDs".into()),
        ))
    }
}

impl From<ModelN<2>> for AnyModel {
    fn from(m: ModelN<2>) -> Self {
        AnyModel::D2(m)
    }
}

impl From<ModelN<3>> for AnyModel {
    fn from(m: ModelN<3>) -> Self {
        AnyModel::D3(m)
    }
}

/// The dimension of a model JSON, from the length of its attractor.
/// The parameters of a Python `lpvds` model: the arrays as `datasets::parse_lpvds_json` reads
/// them, P from the file or else `ds_learn::common_lyapunov` of the A_k.
fn lpvds_parameters<const N: usize>(text: &str) -> Result<ds_models::LpvDsParameters<N>> {
    let model = datasets::parse_lpvds_json::<N>(text, "lpvds JSON")?;
    let lyapunov_matrix = match model.lyapunov_matrix {
        Some(p) => p,
        None => ds_learn::common_lyapunov(&model.matrices)?,
    };
    Ok(ds_models::LpvDsParameters {
        priors: model.priors,
        means: model.means,
        covariances: model.covariances,
        matrices: model.matrices,
        attractor: model.attractor,
        lyapunov_matrix,
    })
}

fn json_dim(doc: &serde_json::Value, field: &str) -> Result<usize> {
    let n = doc
        .get(field)
        .and_then(|a| a.as_array())
        .map(|a| a.len())
        .ok_or_else(|| {
            Failure::invalid(
                Class::Model,
                "Json",
                format!("model JSON: missing array field {field}"),
            )
        })?;
    dim_of(field, n)
}

#[pymethods]
impl LpvDs {
    #[new]
    #[pyo3(signature = (priors, means, covariances, matrices, attractor, lyapunov_matrix))]
    fn new(
        priors: &Bound<'_, PyAny>,
        means: &Bound<'_, PyAny>,
        covariances: &Bound<'_, PyAny>,
        matrices: &Bound<'_, PyAny>,
        attractor: &Bound<'_, PyAny>,
        lyapunov_matrix: &Bound<'_, PyAny>,
    ) -> Result<PyClassInitializer<Self>> {
        match arrays::point(attractor, "attractor")?.len() {
            2 => Self::build(lpv_parts::<2>(
                priors,
                means,
                covariances,
                matrices,
                attractor,
                lyapunov_matrix,
            )?),
            _ => Self::build(lpv_parts::<3>(
                priors,
                means,
                covariances,
                matrices,
                attractor,
                lyapunov_matrix,
            )?),
        }
    }

    /// Reads our model JSON (what `cargo xtask fit-lpvds` writes; schema
    /// `ds_models::LpvDsParameters`, SI units).
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> Result<Py<LpvDs>> {
        let doc: serde_json::Value = serde_json::from_str(text).map_err(json_error)?;
        let parts = match json_dim(&doc, "attractor")? {
            2 => Self::build(
                serde_json::from_value::<ds_models::LpvDsParameters<2>>(doc).map_err(json_error)?,
            )?,
            _ => Self::build(
                serde_json::from_value::<ds_models::LpvDsParameters<3>>(doc).map_err(json_error)?,
            )?,
        };
        Ok(Py::new(py, parts)?)
    }

    /// Reads the JSON written by the public Python `lpvds` package (fields K, M, Prior, Mu,
    /// Sigma, A, attractor, optional P; M = 2 or 3, the layout read from the declared K and M);
    /// without P a common Lyapunov matrix is searched (Eq. eqn_stability), or the model is refused.
    #[staticmethod]
    fn from_lpvds_json(py: Python<'_>, text: &str) -> Result<Py<LpvDs>> {
        // Only a peek at the declared M; the reader itself reports a corrupt file.
        let declared = serde_json::from_str::<serde_json::Value>(text)
            .ok()
            .and_then(|doc| doc.get("M").and_then(serde_json::Value::as_u64));
        let parts = match declared {
            Some(3) => Self::build(lpvds_parameters::<3>(text)?)?,
            // M = 2, and anything else: the reader names a wrong M in its error.
            _ => Self::build(lpvds_parameters::<2>(text)?)?,
        };
        Ok(Py::new(py, parts)?)
    }

    /// Our model JSON of this LPV-DS (schema `ds_models::LpvDsParameters`).
    fn to_json(&self) -> String {
        self.json.clone()
    }

    /// K, the number of GMM components.
    #[getter]
    fn components(&self) -> usize {
        self.components
    }
}

/// The stable Neural ODE (Sec. "Neural ODE"; Manek and Kolter): a nominal MLP projected onto
/// grad V_L . f <= -alpha_L V_L with V_L an ICNN + eps ||x - x*||^2, from its weights JSON
/// (schema `ds_models::StableNodeParameters`, what `cargo xtask train-node` writes).
#[pyclass(module = "dsreach", extends = PyDs, frozen)]
pub struct StableNode;

fn node_model(text: &str) -> Result<AnyModel> {
    let doc: serde_json::Value = serde_json::from_str(text).map_err(json_error)?;
    let n = json_dim(&doc, "attractor")?;
    let parameters: ds_models::StableNodeParameters =
        serde_json::from_value(doc).map_err(json_error)?;
    Ok(match n {
        2 => AnyModel::D2(ModelN::general(ds_models::StableNode::<2>::new(
            parameters,
        )?)),
        _ => AnyModel::D3(ModelN::general(ds_models::StableNode::<3>::new(
            parameters,
        )?)),
    })
}

#[pymethods]
impl StableNode {
    #[new]
    #[pyo3(signature = (weights_json))]
    fn new(weights_json: &str) -> Result<PyClassInitializer<Self>> {
        Ok(sub!(
            StableNode,
            PyDs::new(node_model(weights_json)?, "StableNode".into())
        ))
    }

    /// The same as the constructor: reads the weights JSON.
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> Result<Py<StableNode>> {
        Ok(Py::new(py, Self::new(text)?)?)
    }
}
