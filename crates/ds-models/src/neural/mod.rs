//! Inference for the networks of the Neural ODE (paper, Sec. "Neural ODE"): plain multilayer
//! perceptrons, the input-convex network (ICNN) of the Lyapunov function, and the stable Neural ODE
//! built from them ([`StableNode`]).
//!
//! The passes are hand-written loops over the exported weights, generic over the scalar
//! ([`Real`]): `f64` for values, and a forward-mode [`Dual`] for the Jacobian of a velocity field
//! that itself contains grad V_L. They do not allocate: activations live in fixed stack buffers,
//! which bounds a network to [`MAX_WIDTH`] units per layer and [`MAX_LAYERS`] layers (checked when
//! the network is built).

mod node;
mod real;

pub use node::{LastLayerTerms, NodeLyapunov, StableNode, StableNodeParameters};
pub use real::{Dual, Real};

use crate::Error;

/// The widest layer a network may have (units).
pub const MAX_WIDTH: usize = 64;
/// The most layers (weight matrices) a network may have.
pub const MAX_LAYERS: usize = 6;

/// A hidden-layer activation sigma.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Activation {
    /// tanh(z).
    Tanh,
    /// ln(1 + e^z): convex and increasing, as an ICNN needs.
    Softplus,
}

impl Activation {
    /// (sigma(z), sigma'(z), sigma''(z)).
    #[inline]
    pub fn eval(self, z: f64) -> (f64, f64, f64) {
        match self {
            Self::Tanh => {
                let t = z.tanh();
                let d = 1.0 - t * t;
                (t, d, -2.0 * t * d)
            }
            Self::Softplus => {
                // One exponential: e = exp(-|z|) <= 1.
                let e = (-z.abs()).exp();
                let s = z.max(0.0) + e.ln_1p();
                let p = if z >= 0.0 {
                    1.0 / (1.0 + e)
                } else {
                    e / (1.0 + e)
                };
                (s, p, p * (1.0 - p))
            }
        }
    }
}

/// The smoothed ReLU of Manek and Kolter (2019), sigma_d(z) = 0 for z <= 0, z^2 / (2d) for
/// 0 < z < d, z - d/2 beyond: convex, non-decreasing, continuously differentiable, zero with its
/// slope at 0. Returns (sigma_d, sigma_d', sigma_d'').
#[inline]
pub fn smooth_relu(z: f64, d: f64) -> (f64, f64, f64) {
    if z <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if z < d {
        (z * z / (2.0 * d), z / d, 1.0 / d)
    } else {
        (z - 0.5 * d, 1.0, 0.0)
    }
}

/// A dense layer y = W x + b, W stored row-major (`outputs` rows of `inputs`).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Dense {
    /// Number of inputs.
    pub inputs: usize,
    /// Number of outputs.
    pub outputs: usize,
    /// W, row-major, `outputs * inputs` entries.
    pub weights: Vec<f64>,
    /// b, `outputs` entries (empty for a layer without bias).
    pub bias: Vec<f64>,
}

impl Dense {
    /// Checks the shape and the numbers.
    fn validate(&self, what: &'static str, with_bias: bool) -> Result<(), Error> {
        let bias = if with_bias { self.outputs } else { 0 };
        if self.inputs == 0
            || self.outputs == 0
            || self.weights.len() != self.inputs * self.outputs
            || self.bias.len() != bias
        {
            return Err(Error::NetworkShape {
                what,
                detail: format!(
                    "a {}x{} layer has {} weights and {} biases (expected {} and {bias})",
                    self.outputs,
                    self.inputs,
                    self.weights.len(),
                    self.bias.len(),
                    self.inputs * self.outputs
                ),
            });
        }
        if self.inputs > MAX_WIDTH || self.outputs > MAX_WIDTH {
            return Err(Error::NetworkShape {
                what,
                detail: format!("layers are limited to {MAX_WIDTH} units"),
            });
        }
        if self
            .weights
            .iter()
            .chain(&self.bias)
            .any(|w| !w.is_finite())
        {
            return Err(Error::NotFinite { what });
        }
        Ok(())
    }

    /// out += W x (+ b).
    #[inline]
    fn accumulate<T: Real>(&self, x: &[T], out: &mut [T]) {
        for (i, o) in out.iter_mut().enumerate().take(self.outputs) {
            let row = &self.weights[i * self.inputs..(i + 1) * self.inputs];
            let mut acc = *o;
            for (xj, w) in x.iter().zip(row) {
                acc = acc + *xj * *w;
            }
            if let Some(b) = self.bias.get(i) {
                acc = acc + *b;
            }
            *o = acc;
        }
    }

    /// out += W^T d.
    #[inline]
    fn accumulate_transpose<T: Real>(&self, d: &[T], out: &mut [T]) {
        for (i, di) in d.iter().enumerate().take(self.outputs) {
            let row = &self.weights[i * self.inputs..(i + 1) * self.inputs];
            for (o, w) in out.iter_mut().zip(row) {
                *o = *o + *di * *w;
            }
        }
    }
}

/// The weights of a multilayer perceptron: `layers[0..L-1]` followed by `activation`, the last
/// layer linear.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MlpParameters {
    /// The hidden activation.
    pub activation: Activation,
    /// The layers, input first.
    pub layers: Vec<Dense>,
}

/// A validated multilayer perceptron y = W_L sigma(... sigma(W_1 x + b_1) ...) + b_L.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    parameters: MlpParameters,
}

impl Mlp {
    /// Checks the shapes (each layer's inputs are the previous one's outputs, widths at most
    /// [`MAX_WIDTH`], at most [`MAX_LAYERS`] layers) and that every weight is finite.
    pub fn new(parameters: MlpParameters) -> Result<Self, Error> {
        check_chain("MLP", &parameters.layers)?;
        Ok(Self { parameters })
    }

    /// The weights.
    pub fn parameters(&self) -> &MlpParameters {
        &self.parameters
    }

    /// Input dimension.
    pub fn inputs(&self) -> usize {
        self.parameters.layers[0].inputs
    }

    /// Output dimension.
    pub fn outputs(&self) -> usize {
        self.parameters.layers[self.parameters.layers.len() - 1].outputs
    }

    /// y(x), written to `out[..outputs]`; also returns the last hidden activations (the
    /// features of the last layer) in `features[..width]`.
    #[inline]
    pub(crate) fn forward_with_features<T: Real>(
        &self,
        x: &[T],
        out: &mut [T],
        features: &mut [T; MAX_WIDTH],
    ) {
        let layers = &self.parameters.layers;
        let mut a = [T::constant(0.0); MAX_WIDTH];
        a[..x.len()].copy_from_slice(x);
        let mut width = x.len();
        for layer in &layers[..layers.len() - 1] {
            let mut z = [T::constant(0.0); MAX_WIDTH];
            layer.accumulate(&a[..width], &mut z);
            for zi in z.iter_mut().take(layer.outputs) {
                let (s, ds, _) = self.parameters.activation.eval(zi.value());
                *zi = zi.chain(s, ds);
            }
            a = z;
            width = layer.outputs;
        }
        *features = a;
        for o in out.iter_mut() {
            *o = T::constant(0.0);
        }
        layers[layers.len() - 1].accumulate(&a[..width], out);
    }

    /// y(x) into `out`: `x` of length [`Mlp::inputs`], `out` of length [`Mlp::outputs`] (else
    /// [`Error::NetworkShape`]). Does not allocate.
    pub fn forward(&self, x: &[f64], out: &mut [f64]) -> Result<(), Error> {
        check_lengths("MLP input", x.len(), self.inputs())?;
        check_lengths("MLP output", out.len(), self.outputs())?;
        let mut features = [0.0; MAX_WIDTH];
        self.forward_with_features(x, out, &mut features);
        Ok(())
    }

    /// For a network with one output: y(x), and grad_x y into `gradient`, both slices of length
    /// [`Mlp::inputs`] (else [`Error::NetworkShape`]), by one reverse pass. Does not allocate.
    pub fn value_and_gradient(&self, x: &[f64], gradient: &mut [f64]) -> Result<f64, Error> {
        check_lengths("MLP input", x.len(), self.inputs())?;
        check_lengths("MLP gradient", gradient.len(), self.inputs())?;
        check_lengths("MLP output", 1, self.outputs())?;
        Ok(self.value_and_gradient_unchecked(x, gradient))
    }

    /// [`Mlp::value_and_gradient`] for callers that validated the lengths.
    pub(crate) fn value_and_gradient_unchecked(&self, x: &[f64], gradient: &mut [f64]) -> f64 {
        let layers = &self.parameters.layers;
        let depth = layers.len();
        // Pre-activation slopes of each hidden layer.
        let mut slopes = [[0.0; MAX_WIDTH]; MAX_LAYERS];
        let mut a = [0.0; MAX_WIDTH];
        a[..x.len()].copy_from_slice(x);
        let mut width = x.len();
        for (l, layer) in layers[..depth - 1].iter().enumerate() {
            let mut z = [0.0; MAX_WIDTH];
            layer.accumulate(&a[..width], &mut z);
            for (zi, si) in z.iter_mut().zip(slopes[l].iter_mut()).take(layer.outputs) {
                let (s, ds, _) = self.parameters.activation.eval(*zi);
                *zi = s;
                *si = ds;
            }
            a = z;
            width = layer.outputs;
        }
        let mut y = [0.0];
        layers[depth - 1].accumulate(&a[..width], &mut y);
        // Reverse: delta of the output is 1.
        let mut delta = [0.0; MAX_WIDTH];
        delta[0] = 1.0;
        for l in (0..depth).rev() {
            let layer = &layers[l];
            let mut back = [0.0; MAX_WIDTH];
            layer.accumulate_transpose(&delta[..layer.outputs], &mut back[..layer.inputs]);
            if l > 0 {
                for (b, s) in back.iter_mut().zip(&slopes[l - 1]).take(layer.inputs) {
                    *b *= s;
                }
            }
            delta = back;
        }
        gradient.copy_from_slice(&delta[..x.len()]);
        y[0]
    }
}

/// The weights of an input-convex network g(x) (Amos et al. 2017, as used by Manek and Kolter):
/// z_1 = sigma(W_0 x + b_0), z_{k+1} = sigma(U_k z_k + W_k x + b_k), g = U_K z_K + W_K x + b_K,
/// with sigma = softplus and every U_k >= 0, so g is convex in x.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IcnnParameters {
    /// W_k, b_k (k = 0..=K): the input passed to every layer; the last has one output.
    pub passthrough: Vec<Dense>,
    /// U_k (k = 1..=K), non-negative, without bias.
    pub hidden: Vec<Dense>,
}

/// A validated input-convex network.
#[derive(Clone, Debug, PartialEq)]
pub struct Icnn {
    parameters: IcnnParameters,
}

impl Icnn {
    /// Checks shapes, finiteness and the convexity constraint U_k >= 0
    /// ([`Error::NegativeIcnnWeight`]).
    pub fn new(parameters: IcnnParameters) -> Result<Self, Error> {
        let p = &parameters;
        if p.passthrough.is_empty()
            || p.passthrough.len() > MAX_LAYERS
            || p.hidden.len() + 1 != p.passthrough.len()
        {
            return Err(Error::NetworkShape {
                what: "ICNN",
                detail: format!(
                    "{} passthrough and {} hidden layers (need K + 1 and K, K + 1 <= {MAX_LAYERS})",
                    p.passthrough.len(),
                    p.hidden.len()
                ),
            });
        }
        let inputs = p.passthrough[0].inputs;
        for (k, w) in p.passthrough.iter().enumerate() {
            w.validate("ICNN passthrough layer", true)?;
            let expected_out = if k + 1 == p.passthrough.len() {
                Some(1)
            } else {
                None
            };
            if w.inputs != inputs || expected_out.is_some_and(|o| o != w.outputs) {
                return Err(Error::NetworkShape {
                    what: "ICNN passthrough layer",
                    detail: format!(
                        "layer {k} is {}x{} (inputs must be {inputs}, the last has 1 output)",
                        w.outputs, w.inputs
                    ),
                });
            }
        }
        for (k, u) in p.hidden.iter().enumerate() {
            u.validate("ICNN hidden layer", false)?;
            if u.inputs != p.passthrough[k].outputs || u.outputs != p.passthrough[k + 1].outputs {
                return Err(Error::NetworkShape {
                    what: "ICNN hidden layer",
                    detail: format!("U_{} is {}x{}", k + 1, u.outputs, u.inputs),
                });
            }
            if let Some(&w) = u.weights.iter().find(|w| **w < 0.0) {
                return Err(Error::NegativeIcnnWeight {
                    layer: k + 1,
                    value: w,
                });
            }
        }
        Ok(Self { parameters })
    }

    /// The weights.
    pub fn parameters(&self) -> &IcnnParameters {
        &self.parameters
    }

    /// Input dimension.
    pub fn inputs(&self) -> usize {
        self.parameters.passthrough[0].inputs
    }

    /// g(x), and grad_x g into `gradient[..inputs]`, by a forward and an explicit reverse pass.
    /// Generic over the scalar so that a [`Dual`] pass differentiates the gradient itself (the
    /// Hessian-vector products the Neural ODE's Jacobian needs). The caller validated the lengths.
    #[inline]
    pub(crate) fn value_and_gradient_generic<T: Real>(&self, x: &[T], gradient: &mut [T]) -> T {
        let p = &self.parameters;
        let depth = p.passthrough.len();
        let sigma = Activation::Softplus;
        let mut slopes = [[T::constant(0.0); MAX_WIDTH]; MAX_LAYERS];
        let mut z = [T::constant(0.0); MAX_WIDTH];
        let mut width = 0;
        for k in 0..depth {
            let w = &p.passthrough[k];
            let mut next = [T::constant(0.0); MAX_WIDTH];
            w.accumulate(x, &mut next);
            if k > 0 {
                p.hidden[k - 1].accumulate(&z[..width], &mut next);
            }
            if k + 1 < depth {
                for (n, s) in next.iter_mut().zip(slopes[k].iter_mut()).take(w.outputs) {
                    let (v, dv, ddv) = sigma.eval(n.value());
                    *s = n.chain(dv, ddv);
                    *n = n.chain(v, dv);
                }
            }
            z = next;
            width = w.outputs;
        }
        let g = z[0];
        // Reverse pass: delta_K = 1 at the output.
        for gi in gradient.iter_mut() {
            *gi = T::constant(0.0);
        }
        let mut delta = [T::constant(0.0); MAX_WIDTH];
        delta[0] = T::constant(1.0);
        for k in (0..depth).rev() {
            let w = &p.passthrough[k];
            w.accumulate_transpose(&delta[..w.outputs], gradient);
            if k == 0 {
                break;
            }
            let u = &p.hidden[k - 1];
            let mut back = [T::constant(0.0); MAX_WIDTH];
            u.accumulate_transpose(&delta[..u.outputs], &mut back[..u.inputs]);
            for (b, s) in back.iter_mut().zip(&slopes[k - 1]).take(u.inputs) {
                *b = *b * *s;
            }
            delta = back;
        }
        g
    }

    /// g(x) and grad g(x) in `f64`; both slices of length [`Icnn::inputs`] (else
    /// [`Error::NetworkShape`]). Does not allocate.
    pub fn value_and_gradient(&self, x: &[f64], gradient: &mut [f64]) -> Result<f64, Error> {
        check_lengths("ICNN input", x.len(), self.inputs())?;
        check_lengths("ICNN gradient", gradient.len(), self.inputs())?;
        Ok(self.value_and_gradient_generic(x, gradient))
    }
}

fn check_lengths(what: &'static str, found: usize, expected: usize) -> Result<(), Error> {
    if found == expected {
        Ok(())
    } else {
        Err(Error::NetworkShape {
            what,
            detail: format!("{found} entries, the network has {expected}"),
        })
    }
}

fn check_chain(what: &'static str, layers: &[Dense]) -> Result<(), Error> {
    if layers.is_empty() || layers.len() > MAX_LAYERS {
        return Err(Error::NetworkShape {
            what,
            detail: format!("{} layers (need 1 to {MAX_LAYERS})", layers.len()),
        });
    }
    for (k, layer) in layers.iter().enumerate() {
        layer.validate(what, true)?;
        if k > 0 && layer.inputs != layers[k - 1].outputs {
            return Err(Error::NetworkShape {
                what,
                detail: format!(
                    "layer {k} takes {} inputs but layer {} gives {}",
                    layer.inputs,
                    k - 1,
                    layers[k - 1].outputs
                ),
            });
        }
    }
    Ok(())
}

/// The weights of a learned value function V_theta (paper, Sec. "Neural ODE": an MLP regressed on
/// rollout targets): V_theta(x) = output_scale * net((x - centre) / scale), one output.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ValueNetworkParameters {
    /// The centre of the input normalisation (state units).
    pub centre: Vec<f64>,
    /// s > 0, the input normalisation length (state units).
    pub scale: f64,
    /// The output scale (units of h, i.e. state length).
    pub output_scale: f64,
    /// The network: `centre.len()` inputs, one output.
    pub network: MlpParameters,
}

/// A validated value network.
#[derive(Clone, Debug, PartialEq)]
pub struct ValueNetwork<const N: usize> {
    parameters: ValueNetworkParameters,
    network: Mlp,
    centre: [f64; N],
}

impl<const N: usize> ValueNetwork<N> {
    /// Checks shapes (N inputs, one output) and numbers.
    pub fn new(parameters: ValueNetworkParameters) -> Result<Self, Error> {
        let network = Mlp::new(parameters.network.clone())?;
        if parameters.centre.len() != N || network.inputs() != N || network.outputs() != 1 {
            return Err(Error::NetworkShape {
                what: "value network",
                detail: format!(
                    "centre of {} entries, network {} -> {}, for a {N}-D state and a scalar value",
                    parameters.centre.len(),
                    network.inputs(),
                    network.outputs()
                ),
            });
        }
        crate::check_positive(&[
            ("value network scale", parameters.scale),
            ("value network output scale", parameters.output_scale),
        ])?;
        if parameters.centre.iter().any(|c| !c.is_finite()) {
            return Err(Error::NotFinite {
                what: "value network centre",
            });
        }
        let mut centre = [0.0; N];
        centre.copy_from_slice(&parameters.centre);
        Ok(Self {
            parameters,
            network,
            centre,
        })
    }

    /// The weights.
    pub fn parameters(&self) -> &ValueNetworkParameters {
        &self.parameters
    }

    /// V_theta(x) and grad V_theta(x) (one forward and one reverse pass, no allocation).
    pub fn value_and_gradient(
        &self,
        x: &nalgebra::SVector<f64, N>,
    ) -> (f64, nalgebra::SVector<f64, N>) {
        let s = self.parameters.scale;
        let mut xt = [0.0; N];
        for k in 0..N {
            xt[k] = (x[k] - self.centre[k]) / s;
        }
        let mut g = [0.0; N];
        let v = self.network.value_and_gradient_unchecked(&xt, &mut g);
        let c = self.parameters.output_scale;
        (c * v, nalgebra::SVector::from(g) * (c / s))
    }
}
