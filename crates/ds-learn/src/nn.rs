//! Network building blocks on the [`Tape`](crate::tape::Tape): multilayer perceptrons, the
//! input-convex network with its input gradient written as forward operations, initialisation,
//! Adam, and the export to the inference weights of `ds_models::neural`.

use crate::rng::SplitMix64;
use crate::tape::{Map, Tape, Var};
use crate::Error;
use ds_models::neural::{Activation, Dense, IcnnParameters, MlpParameters};
use nalgebra::DMatrix;

/// The most Adam steps a training may take (`NodeSettings::iterations`,
/// `ValueNetSettings::iterations`): about an hour of NODE training on JShape.
pub const MAX_TRAINING_ITERATIONS: usize = 1_000_000;

/// Glorot-uniform weights (rows x cols) and a zero bias column.
fn glorot(rows: usize, cols: usize, rng: &mut SplitMix64) -> DMatrix<f64> {
    let limit = (6.0 / (rows + cols) as f64).sqrt();
    DMatrix::from_fn(rows, cols, |_, _| limit * (2.0 * rng.uniform() - 1.0))
}

/// The trainable matrices of an MLP: W_1, b_1, ..., W_L, b_L.
pub(crate) fn init_mlp(widths: &[usize], rng: &mut SplitMix64) -> Vec<DMatrix<f64>> {
    let mut out = Vec::new();
    for w in widths.windows(2) {
        out.push(glorot(w[1], w[0], rng));
        out.push(DMatrix::zeros(w[1], 1));
    }
    out
}

/// The MLP on the tape for the batch `x` (one sample per column); returns the output.
pub(crate) fn mlp(tape: &mut Tape, params: &[Var], activation: Activation, x: Var) -> Var {
    let map = match activation {
        Activation::Tanh => Map::Tanh,
        Activation::Softplus => Map::Softplus,
    };
    let layers = params.len() / 2;
    let mut a = x;
    for l in 0..layers {
        let z = tape.matmul(params[2 * l], a);
        let z = tape.add_column(z, params[2 * l + 1]);
        a = if l + 1 < layers { tape.map(z, map) } else { z };
    }
    a
}

fn dense(w: &DMatrix<f64>, b: Option<&DMatrix<f64>>) -> Dense {
    Dense {
        inputs: w.ncols(),
        outputs: w.nrows(),
        // Row-major.
        weights: w.transpose().as_slice().to_vec(),
        bias: b.map_or_else(Vec::new, |b| b.as_slice().to_vec()),
    }
}

/// The inference weights of a trained MLP.
pub(crate) fn export_mlp(params: &[DMatrix<f64>], activation: Activation) -> MlpParameters {
    MlpParameters {
        activation,
        layers: params
            .chunks(2)
            .map(|wb| dense(&wb[0], Some(&wb[1])))
            .collect(),
    }
}

/// The trainable matrices of an ICNN with hidden widths `hidden` on `inputs` inputs, in the
/// order W_0, b_0, ..., W_K, b_K, U_1, ..., U_K. U_k starts small and non-negative.
pub(crate) fn init_icnn(
    inputs: usize,
    hidden: &[usize],
    rng: &mut SplitMix64,
) -> Vec<DMatrix<f64>> {
    let mut widths = hidden.to_vec();
    widths.push(1);
    let mut out = Vec::new();
    for &w in &widths {
        out.push(glorot(w, inputs, rng));
        out.push(DMatrix::zeros(w, 1));
    }
    for k in 1..widths.len() {
        let limit = (1.0 / widths[k - 1] as f64).sqrt();
        out.push(DMatrix::from_fn(widths[k], widths[k - 1], |_, _| {
            limit * rng.uniform()
        }));
    }
    out
}

/// Number of passthrough layers (K + 1) of an ICNN parameter list.
fn icnn_depth(count: usize) -> usize {
    // 2 (K + 1) + K = count.
    (count + 1) / 3
}

/// Projects the ICNN's hidden weights onto U_k >= 0 (the convexity constraint).
pub(crate) fn project_icnn(params: &mut [DMatrix<f64>]) {
    let depth = icnn_depth(params.len());
    for u in &mut params[2 * depth..] {
        u.apply(|w| *w = w.max(0.0));
    }
}

/// g(x) (1 x B) and grad_x g (N x B) of the ICNN on the tape: the forward pass, then its reverse
/// pass written as forward operations (delta_K = 1, delta_{k-1} = (U_k^T delta_k) .* sigma'(z_{k-1}),
/// grad g = sum_k W_k^T delta_k), so that the tape can differentiate a loss built on grad g.
pub(crate) fn icnn(tape: &mut Tape, params: &[Var], x: Var) -> (Var, Var) {
    let depth = icnn_depth(params.len());
    let batch = tape.value(x).ncols();
    let mut slopes = Vec::new();
    let mut a = x;
    let mut g = x;
    for k in 0..depth {
        let mut z = tape.matmul(params[2 * k], x);
        z = tape.add_column(z, params[2 * k + 1]);
        if k > 0 {
            let u = tape.matmul(params[2 * depth + k - 1], a);
            z = tape.add(z, u);
        }
        if k + 1 < depth {
            slopes.push(tape.map(z, Map::Sigmoid));
            a = tape.map(z, Map::Softplus);
        } else {
            g = z;
        }
    }
    let mut delta = tape.leaf(DMatrix::from_element(1, batch, 1.0));
    let mut grad = tape.matmul_transposed(params[2 * (depth - 1)], delta);
    for k in (1..depth).rev() {
        let back = tape.matmul_transposed(params[2 * depth + k - 1], delta);
        delta = tape.mul(back, slopes[k - 1]);
        let term = tape.matmul_transposed(params[2 * (k - 1)], delta);
        grad = tape.add(grad, term);
    }
    (g, grad)
}

/// The inference weights of a trained ICNN.
pub(crate) fn export_icnn(params: &[DMatrix<f64>]) -> IcnnParameters {
    let depth = icnn_depth(params.len());
    IcnnParameters {
        passthrough: (0..depth)
            .map(|k| dense(&params[2 * k], Some(&params[2 * k + 1])))
            .collect(),
        hidden: params[2 * depth..].iter().map(|u| dense(u, None)).collect(),
    }
}

/// The learning-rate factor at step `it` of `total`: a cosine from 1 down to 1%.
fn cosine_schedule(it: usize, total: usize) -> f64 {
    let t = it as f64 / total.max(1) as f64;
    0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
}

/// Adam (Kingma and Ba 2015) with the usual defaults beta1 = 0.9, beta2 = 0.999, eps = 1e-8.
#[derive(Debug)]
struct Adam {
    learning_rate: f64,
    step: i32,
    first: Vec<DMatrix<f64>>,
    second: Vec<DMatrix<f64>>,
}

impl Adam {
    fn new(params: &[DMatrix<f64>], learning_rate: f64) -> Self {
        let zeros: Vec<_> = params
            .iter()
            .map(|p| DMatrix::zeros(p.nrows(), p.ncols()))
            .collect();
        Self {
            learning_rate,
            step: 0,
            first: zeros.clone(),
            second: zeros,
        }
    }

    /// One update with the given learning rate factor (for a schedule).
    fn update(&mut self, params: &mut [DMatrix<f64>], grads: &[DMatrix<f64>], rate_factor: f64) {
        const B1: f64 = 0.9;
        const B2: f64 = 0.999;
        self.step += 1;
        let c1 = 1.0 - B1.powi(self.step);
        let c2 = 1.0 - B2.powi(self.step);
        let lr = self.learning_rate * rate_factor;
        for ((p, g), (m, v)) in params
            .iter_mut()
            .zip(grads)
            .zip(self.first.iter_mut().zip(self.second.iter_mut()))
        {
            for i in 0..p.len() {
                m[i] = B1 * m[i] + (1.0 - B1) * g[i];
                v[i] = B2 * v[i] + (1.0 - B2) * g[i] * g[i];
                p[i] -= lr * (m[i] / c1) / ((v[i] / c2).sqrt() + 1e-8);
            }
        }
    }
}

/// Full-batch Adam on `params` for `iterations` steps with the cosine schedule: each step builds
/// the loss on a fresh tape (`loss` returns the tape, the loss and the parameters' variables in
/// the order of `params`), updates, then applies `project` (e.g. the ICNN's U_k >= 0).
/// `progress(steps, loss)` reports the loss after `steps` steps: before the first step, every 100
/// steps and after the last. Returns the loss of the final parameters; a non-finite loss stops
/// with [`Error::NotFinite`] naming `what`. The callers check `iterations` against
/// [`MAX_TRAINING_ITERATIONS`].
pub(crate) fn train(
    params: &mut [DMatrix<f64>],
    iterations: usize,
    learning_rate: f64,
    what: &'static str,
    loss: impl Fn(&[DMatrix<f64>]) -> (Tape, Var, Vec<Var>),
    project: impl Fn(&mut [DMatrix<f64>]),
    progress: &mut dyn FnMut(usize, f64),
) -> Result<f64, Error> {
    let mut adam = Adam::new(params, learning_rate);
    for it in 0..iterations {
        let (tape, l, vars) = loss(params);
        let value = tape.value(l)[(0, 0)];
        if !value.is_finite() {
            return Err(Error::NotFinite { what });
        }
        // The loss after `it` steps (the initial loss first).
        if it % 100 == 0 {
            progress(it, value);
        }
        let grads = tape.gradients(l);
        let g: Vec<DMatrix<f64>> = vars.iter().map(|v| grads[v.index()].clone()).collect();
        adam.update(params, &g, cosine_schedule(it, iterations));
        project(params);
    }
    let (tape, l, _) = loss(params);
    let value = tape.value(l)[(0, 0)];
    if !value.is_finite() {
        return Err(Error::NotFinite { what });
    }
    progress(iterations, value);
    Ok(value)
}
