//! The SE(3) LieFlow DS (paper, Sec. "SE(3) LieFlow on the Franka Arm"; after Urain et al.'s
//! stable Lie-group vector fields): a learned bijection psi: R^6 -> R^6 of the goal chart
//! x_hat = Log(H_o^-1 H) (crate `se3`, `GoalChart`: translation first, rho in metres, then the
//! rotation vector phi in radians) onto a latent space where the dynamics are y_dot = -alpha y.
//! The task-space field is x_hat_dot = J_psi(x_hat)^-1 (-alpha psi(x_hat)) and its flow is known
//! in closed form, x_hat(t) = psi^-1(e^{-alpha t} psi(x_hat_0)) (docs/math.md, "SE(3) LieFlow").
//!
//! psi(x) = Phi(S^-1 (x - x*)) - Phi(0), S = diag(scales), Phi a chain of additive coupling
//! layers on the halves (a, b) in R^3 x R^3 of the state: each layer applies a fixed orthogonal
//! mixing Q_k, then a <- a + t_k(b) with the cosine-MLP conditioner
//! t_k(b) = C_k b + sum_j w_kj cos(omega_kj . b + beta_kj) (`ds_learn::fit_lieflow` trains C, w,
//! omega and beta and keeps Q fixed from a seed). A layer's Jacobian is [[I, T'], [0, I]] Q_k with
//! T'(b) = C - sum_j w_j sin(omega_j . b + beta_j) omega_j^T, so ||T'|| <= G_k = ||C||_F +
//! sum_j ||w_j|| ||omega_j|| everywhere and each layer and its inverse have norm at most
//! (G_k + sqrt(G_k^2 + 4)) / 2: psi and psi^-1 have global Lipschitz bounds
//! ([`LieBijection::lipschitz`], [`LieBijection::inverse_lipschitz`]), which the certificate
//! V_L = ||psi||^2 needs. The inverse is exact (subtract the same shift, apply Q_k^T).
//!
//! Passes are generic over the scalar ([`Real`]); the Jacobian of the field comes from one
//! forward-mode [`Dual`] pass. Nothing allocates after construction.

use crate::neural::{Dual, Real};
use crate::{DynamicalSystem, Error, LyapunovFunction, StabilityCertificate};
use nalgebra::{Matrix6, Vector6};
use std::sync::Arc;

mod flow;
mod trig;

/// The most coupling layers a LieFlow bijection may have.
pub const MAX_LIE_LAYERS: usize = 32;
/// The most random-Fourier features a LieFlow conditioner may have.
pub const MAX_LIE_FEATURES: usize = 64;
/// The largest |Q^T Q - I| entry a mixing matrix may have; the norm bounds carry the factor
/// (1 + 3 this) per layer (||Q||_2^2 = ||Q^T Q||_2 <= 1 + 6 this).
pub const ORTHOGONALITY_TOLERANCE: f64 = 1e-12;

/// One coupling layer: z <- Q z, then a <- a + t(b) on the halves z = (a, b), with
/// t(b) = C b + sum_j w_j cos(omega_j . b + beta_j) (normalised units).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LieCouplingParameters {
    /// Q, orthogonal 6 x 6, row-major (36 entries).
    pub mixing: Vec<f64>,
    /// omega_j, F x 3 row-major (1 / normalised length).
    pub frequencies: Vec<f64>,
    /// beta_j (rad), F entries.
    pub phases: Vec<f64>,
    /// W = [w_1 .. w_F], 3 x F row-major (normalised length).
    pub weights: Vec<f64>,
    /// C, 3 x 3 row-major (dimensionless).
    pub linear: Vec<f64>,
}

/// The weights of a LieFlow DS (the JSON export of `ds_learn::fit_lieflow`).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LieFlowParameters {
    /// x*, the chart point mapped to the latent origin (translation m, then rotation vector
    /// rad); 0 for the goal chart, whose origin is the goal pose.
    pub attractor: Vec<f64>,
    /// S's six entries (> 0; m for the first three, rad for the last three).
    pub scales: Vec<f64>,
    /// The coupling layers, applied in order.
    pub layers: Vec<LieCouplingParameters>,
    /// alpha, the latent decay rate (1/s, > 0).
    pub rate: f64,
}

#[derive(Clone, Debug)]
struct Layer {
    mixing: [[f64; 6]; 6],
    frequencies: Vec<[f64; 3]>,
    phases: Vec<f64>,
    /// w_j, the columns of W.
    weights: Vec<[f64; 3]>,
    linear: [[f64; 3]; 3],
    /// ||C||_F + sum ||w_j|| ||omega_j|| >= ||T'(b)||_2 everywhere.
    slope_bound: f64,
    /// K = sum ||w_j|| ||omega_j||^2, the Lipschitz constant of T' (and the bound of ||D^2 t||).
    bend_bound: f64,
    /// The features by coordinate, for the inverse pass's vectorised loops.
    columns: Box<FeatureColumns>,
    /// J = sum ||w_j|| ||omega_j||^3, the Lipschitz constant of b -> sum_j w_j cos(omega_j . b +
    /// beta_j) omega_j omega_j^T in the tensor Frobenius norm.
    twist_bound: f64,
}

/// A layer's features by coordinate (a structure of arrays, each indexed by feature j and
/// padded with zero features up to a multiple of four), so that the inverse pass's sums over
/// features run over contiguous memory without a tail and vectorise. A zero feature (omega = 0,
/// beta = 0, w = 0) adds nothing to t, T', A, A[v, v] or the bound of ||A||_F.
#[derive(Clone, Debug)]
struct FeatureColumns {
    /// The feature count rounded up to a multiple of four (at most [`MAX_LIE_FEATURES`]).
    padded: usize,
    /// omega_j's three entries.
    omega: [[f64; MAX_LIE_FEATURES]; 3],
    /// beta_j.
    phase: [f64; MAX_LIE_FEATURES],
    /// w_j's three entries.
    weight: [[f64; MAX_LIE_FEATURES]; 3],
    /// ||omega_j||^2.
    omega_squared: [f64; MAX_LIE_FEATURES],
}

impl FeatureColumns {
    /// From at most [`MAX_LIE_FEATURES`] features.
    fn new(frequencies: &[[f64; 3]], phases: &[f64], weights: &[[f64; 3]]) -> Box<Self> {
        let mut out = Box::new(Self {
            padded: frequencies.len().div_ceil(4) * 4,
            omega: [[0.0; MAX_LIE_FEATURES]; 3],
            phase: [0.0; MAX_LIE_FEATURES],
            weight: [[0.0; MAX_LIE_FEATURES]; 3],
            omega_squared: [0.0; MAX_LIE_FEATURES],
        });
        for (j, ((o, &be), w)) in frequencies.iter().zip(phases).zip(weights).enumerate() {
            for c in 0..3 {
                out.omega[c][j] = o[c];
                out.weight[c][j] = w[c];
            }
            out.phase[j] = be;
            out.omega_squared[j] = o[0] * o[0] + o[1] * o[1] + o[2] * o[2];
        }
        out
    }
}

impl Layer {
    /// t(b).
    #[inline]
    fn shift<T: Real>(&self, b: &[T; 3]) -> [T; 3] {
        let mut t = [T::constant(0.0); 3];
        for (r, tr) in t.iter_mut().enumerate() {
            let c = &self.linear[r];
            *tr = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
        }
        for ((om, &be), w) in self.frequencies.iter().zip(&self.phases).zip(&self.weights) {
            let arg = b[0] * om[0] + b[1] * om[1] + b[2] * om[2] + be;
            let c = arg.chain(arg.value().cos(), -arg.value().sin());
            for r in 0..3 {
                t[r] = t[r] + c * w[r];
            }
        }
        t
    }

    /// T'(b) v = C v - sum_j w_j sin(omega_j . b + beta_j) (omega_j . v).
    #[inline]
    fn shift_derivative_times<T: Real>(&self, b: &[T; 3], v: &[T; 3]) -> [T; 3] {
        let mut out = [T::constant(0.0); 3];
        for (r, o) in out.iter_mut().enumerate() {
            let c = &self.linear[r];
            *o = v[0] * c[0] + v[1] * c[1] + v[2] * c[2];
        }
        for ((om, &be), w) in self.frequencies.iter().zip(&self.phases).zip(&self.weights) {
            let arg = b[0] * om[0] + b[1] * om[1] + b[2] * om[2] + be;
            let s = arg.chain(arg.value().sin(), arg.value().cos());
            let dv = v[0] * om[0] + v[1] * om[1] + v[2] * om[2];
            let sd = s * dv;
            for r in 0..3 {
                out[r] = out[r] + sd * (-w[r]);
            }
        }
        out
    }

    #[inline]
    fn mix<T: Real>(&self, z: &[T; 6]) -> [T; 6] {
        std::array::from_fn(|r| {
            let q = &self.mixing[r];
            let mut s = z[0] * q[0];
            for c in 1..6 {
                s = s + z[c] * q[c];
            }
            s
        })
    }

    /// Q^T z.
    #[inline]
    fn unmix<T: Real>(&self, z: &[T; 6]) -> [T; 6] {
        std::array::from_fn(|c| {
            let mut s = z[0] * self.mixing[0][c];
            for r in 1..6 {
                s = s + z[r] * self.mixing[r][c];
            }
            s
        })
    }
}

/// The Euclidean norm of a 3-vector.
#[inline]
fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The spectral norm bound (g + sqrt(g^2 + 4)) / 2 of [[I, G], [0, I]] and its inverse for
/// ||G||_2 <= g (the singular values of the block shear are those of the 2 x 2 shear by each
/// singular value of G, and 1).
#[inline]
fn shear_norm(g_max: f64) -> f64 {
    0.5 * (g_max + (g_max * g_max + 4.0).sqrt())
}

fn finite(what: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}

fn shape(detail: String) -> Error {
    Error::NetworkShape {
        what: "LieFlow bijection",
        detail,
    }
}

/// The bijection psi: R^6 -> R^6 with psi(x*) = 0 (module docs).
#[derive(Clone, Debug)]
pub struct LieBijection {
    parameters: LieFlowParameters,
    attractor: Vector6<f64>,
    scales: [f64; 6],
    layers: Vec<Layer>,
    /// Phi(0), subtracted so that psi(x*) = 0.
    offset: [f64; 6],
    /// ||Phi(0)||, the scale of the inverse pass's absolute rounding (`LieBijection::rounding`).
    offset_norm: f64,
    /// prod_k (1 + 3 tol) (G_k + sqrt(G_k^2 + 4)) / 2, the bound of ||J_Phi|| and ||J_Phi^-1||.
    chain_bound: f64,
}

impl LieBijection {
    /// Validates the weights: lengths (6 attractor and scale entries, 36 mixing, F x 3
    /// frequencies, F phases, 3 x F weights, 9 linear), finite values, positive scales,
    /// orthogonal mixing (to [`ORTHOGONALITY_TOLERANCE`]), at most [`MAX_LIE_LAYERS`] layers of at
    /// most [`MAX_LIE_FEATURES`] features. The rate is not looked at (see [`LieFlowDs::new`]).
    pub fn new(parameters: LieFlowParameters) -> Result<Self, Error> {
        let p = &parameters;
        for (what, v) in [("attractor", &p.attractor), ("scales", &p.scales)] {
            if v.len() != 6 {
                return Err(Error::LengthMismatch {
                    what,
                    expected: 6,
                    found: v.len(),
                });
            }
        }
        for &a in &p.attractor {
            finite("attractor", a)?;
        }
        for &s in &p.scales {
            crate::check_positive(&[("LieFlow scale", s)])?;
        }
        if p.layers.len() > MAX_LIE_LAYERS {
            return Err(shape(format!(
                "{} coupling layers, at most {MAX_LIE_LAYERS}",
                p.layers.len()
            )));
        }
        let mut layers = Vec::with_capacity(p.layers.len());
        for (k, l) in p.layers.iter().enumerate() {
            let n = l.phases.len();
            if n > MAX_LIE_FEATURES {
                return Err(shape(format!(
                    "layer {k}: {n} features, at most {MAX_LIE_FEATURES}"
                )));
            }
            for (what, len, expected) in [
                ("mixing", l.mixing.len(), 36),
                ("frequencies", l.frequencies.len(), 3 * n),
                ("weights", l.weights.len(), 3 * n),
                ("linear", l.linear.len(), 9),
            ] {
                if len != expected {
                    return Err(shape(format!(
                        "layer {k}: {len} {what} entries, expected {expected} ({n} phases)"
                    )));
                }
            }
            for (what, v) in [
                ("coupling mixing", &l.mixing),
                ("coupling frequency", &l.frequencies),
                ("coupling phase", &l.phases),
                ("coupling weight", &l.weights),
                ("coupling linear term", &l.linear),
            ] {
                for &x in v {
                    finite(what, x)?;
                }
            }
            let mixing: [[f64; 6]; 6] =
                std::array::from_fn(|r| std::array::from_fn(|c| l.mixing[6 * r + c]));
            let q = Matrix6::from_fn(|r, c| mixing[r][c]);
            let defect = (q.transpose() * q - Matrix6::identity()).amax();
            if defect.is_nan() || defect > ORTHOGONALITY_TOLERANCE {
                return Err(shape(format!(
                    "layer {k}: the mixing is not orthogonal (largest |Q^T Q - I| entry {defect:e}, at most {ORTHOGONALITY_TOLERANCE:e})"
                )));
            }
            let frequencies: Vec<[f64; 3]> = (0..n)
                .map(|j| {
                    [
                        l.frequencies[3 * j],
                        l.frequencies[3 * j + 1],
                        l.frequencies[3 * j + 2],
                    ]
                })
                .collect();
            let weights: Vec<[f64; 3]> = (0..n)
                .map(|j| [l.weights[j], l.weights[n + j], l.weights[2 * n + j]])
                .collect();
            let linear: [[f64; 3]; 3] =
                std::array::from_fn(|r| std::array::from_fn(|c| l.linear[3 * r + c]));
            let slope_bound = l.linear.iter().map(|c| c * c).sum::<f64>().sqrt()
                + weights
                    .iter()
                    .zip(&frequencies)
                    .map(|(w, om)| norm3(w) * norm3(om))
                    .sum::<f64>();
            finite("coupling slope bound", slope_bound)?;
            let bend_bound = weights
                .iter()
                .zip(&frequencies)
                .map(|(w, om)| norm3(w) * (om[0] * om[0] + om[1] * om[1] + om[2] * om[2]))
                .sum::<f64>();
            finite("coupling bend bound", bend_bound)?;
            let twist_bound = weights
                .iter()
                .zip(&frequencies)
                .map(|(w, om)| norm3(w) * norm3(om).powi(3))
                .sum::<f64>();
            finite("coupling twist bound", twist_bound)?;
            let columns = FeatureColumns::new(&frequencies, &l.phases, &weights);
            layers.push(Layer {
                mixing,
                frequencies,
                phases: l.phases.clone(),
                weights,
                linear,
                slope_bound,
                bend_bound,
                columns,
                twist_bound,
            });
        }
        let chain_bound: f64 = layers
            .iter()
            .map(|l| shear_norm(l.slope_bound) * (1.0 + 3.0 * ORTHOGONALITY_TOLERANCE))
            .product();
        let mut out = Self {
            attractor: Vector6::from_iterator(p.attractor.iter().copied()),
            scales: std::array::from_fn(|k| p.scales[k]),
            layers,
            offset: [0.0; 6],
            offset_norm: 0.0,
            chain_bound,
            parameters,
        };
        out.offset = out.chain([0.0; 6]);
        for &o in &out.offset {
            finite("Phi(0)", o)?;
        }
        out.offset_norm = out.offset.iter().map(|o| o * o).sum::<f64>().sqrt();
        if !(out.lipschitz().is_finite() && out.inverse_lipschitz().is_finite()) {
            return Err(Error::NotFinite {
                what: "Lipschitz bound of the LieFlow bijection",
            });
        }
        Ok(out)
    }

    /// The weights it was built from.
    pub fn parameters(&self) -> &LieFlowParameters {
        &self.parameters
    }

    /// x*, with psi(x*) = 0.
    pub fn attractor(&self) -> &Vector6<f64> {
        &self.attractor
    }

    /// Phi(z) of a normalised z (no offset).
    #[inline]
    fn chain<T: Real>(&self, z: [T; 6]) -> [T; 6] {
        let mut z = z;
        for l in &self.layers {
            z = l.mix(&z);
            let t = l.shift(&[z[3], z[4], z[5]]);
            for r in 0..3 {
                z[r] = z[r] + t[r];
            }
        }
        z
    }

    #[inline]
    fn normalise<T: Real>(&self, x: &[T; 6]) -> [T; 6] {
        std::array::from_fn(|k| (x[k] + (-self.attractor[k])) * (1.0 / self.scales[k]))
    }

    /// psi(x), generic over the scalar.
    #[inline]
    pub fn forward_real<T: Real>(&self, x: &[T; 6]) -> [T; 6] {
        let phi = self.chain(self.normalise(x));
        std::array::from_fn(|k| phi[k] + (-self.offset[k]))
    }

    /// psi(x). NaN at a non-finite x.
    pub fn forward(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let x: [f64; 6] = std::array::from_fn(|k| x[k]);
        Vector6::from(self.forward_real(&x))
    }

    /// psi(x) and J_psi(x) = d psi / dx (one forward-mode pass).
    pub fn forward_with_jacobian(&self, x: &Vector6<f64>) -> (Vector6<f64>, Matrix6<f64>) {
        let x: [f64; 6] = std::array::from_fn(|k| x[k]);
        let y = self.forward_real(&Dual::<6>::variables(&x));
        (
            Vector6::from_fn(|r, _| y[r].value),
            Matrix6::from_fn(|r, c| y[r].tangent[c]),
        )
    }

    /// psi^-1(y), exact: each layer's shift is subtracted and its mixing undone, in reverse.
    pub fn inverse(&self, y: &Vector6<f64>) -> Vector6<f64> {
        let mut z: [f64; 6] = std::array::from_fn(|k| y[k] + self.offset[k]);
        for l in self.layers.iter().rev() {
            let t = l.shift(&[z[3], z[4], z[5]]);
            for r in 0..3 {
                z[r] -= t[r];
            }
            z = l.unmix(&z);
        }
        Vector6::from_fn(|k, _| self.attractor[k] + self.scales[k] * z[k])
    }

    /// Phi(z) with the conditioner input b_k of every layer (at most [`MAX_LIE_LAYERS`]).
    #[inline]
    fn chain_with_inputs<T: Real>(&self, z: [T; 6]) -> ([T; 6], [[T; 3]; MAX_LIE_LAYERS]) {
        let mut inputs = [[T::constant(0.0); 3]; MAX_LIE_LAYERS];
        let mut z = z;
        for (l, input) in self.layers.iter().zip(inputs.iter_mut()) {
            z = l.mix(&z);
            *input = [z[3], z[4], z[5]];
            let t = l.shift(input);
            for r in 0..3 {
                z[r] = z[r] + t[r];
            }
        }
        (z, inputs)
    }

    /// S J_Phi^-1 v, J_Phi at the point whose conditioner inputs are `inputs`: the chain's
    /// Jacobian inverted layer by layer ([[I, T'], [0, I]]^-1 = [[I, -T'], [0, I]], then Q^T).
    #[inline]
    fn pull_back<T: Real>(&self, inputs: &[[T; 3]; MAX_LIE_LAYERS], v: [T; 6]) -> [T; 6] {
        let mut v = v;
        for (l, input) in self.layers.iter().zip(inputs.iter()).rev() {
            let d = l.shift_derivative_times(input, &[v[3], v[4], v[5]]);
            for r in 0..3 {
                v[r] = v[r] - d[r];
            }
            v = l.unmix(&v);
        }
        std::array::from_fn(|k| v[k] * self.scales[k])
    }

    /// A global Lipschitz bound of psi: prod_k (1 + 3 tol) (G_k + sqrt(G_k^2 + 4)) / 2 / min S,
    /// rounded up by a relative 1e-12.
    pub fn lipschitz(&self) -> f64 {
        let min = self.scales.iter().copied().fold(f64::INFINITY, f64::min);
        self.chain_bound / min * (1.0 + 1e-12)
    }

    /// A global Lipschitz bound L_inv of psi^-1 (so ||psi(x)|| >= ||x - x*|| / L_inv): max S times
    /// the same product (a block shear and its inverse have the same norm).
    pub fn inverse_lipschitz(&self) -> f64 {
        let max = self.scales.iter().copied().fold(0.0, f64::max);
        self.chain_bound * max * (1.0 + 1e-12)
    }
}

/// V_L = ||psi(x)||^2 of the LieFlow DS: V_L_dot = -2 alpha V_L along the field (alpha_L =
/// 2 alpha), V_L >= ||x - x*||^2 / L_inv^2. Its sublevel sets are psi^-1 of balls: connected and
/// containing x*, which is what the terminal level needs (docs/math.md, "Latent-space DS").
#[derive(Clone, Debug)]
pub struct LieFlowLyapunov {
    bijection: LieBijection,
}

impl LyapunovFunction<6> for LieFlowLyapunov {
    fn value_and_gradient(&self, x: &Vector6<f64>) -> (f64, Vector6<f64>) {
        let (y, j) = self.bijection.forward_with_jacobian(x);
        (y.norm_squared(), 2.0 * j.transpose() * y)
    }

    /// ||psi(x)||^2 from one plain forward pass (no tangents).
    fn value(&self, x: &Vector6<f64>) -> f64 {
        self.bijection.forward(x).norm_squared()
    }

    /// (radius / L_inv)^2.
    fn sphere_minimum(&self, radius: f64) -> f64 {
        let r = radius / self.bijection.inverse_lipschitz();
        r * r
    }
}

/// The SE(3) LieFlow DS on the goal chart: x_hat_dot = J_psi(x_hat)^-1 (-alpha psi(x_hat)),
/// stable by construction with the certificate [`LieFlowLyapunov`] (alpha_L = 2 alpha,
/// c1 = 1 / L_inv^2), and its closed-form flow [`LieFlowDs::flow`] (also as a [`crate::Flow`],
/// with the exact sensitivity and proven window bounds).
///
/// # Examples
/// ```
/// use ds_models::lieflow::{LieCouplingParameters, LieFlowDs, LieFlowParameters};
/// use ds_models::DynamicalSystem;
/// use nalgebra::Vector6;
///
/// let mut mixing = vec![0.0; 36];
/// for k in 0..6 { mixing[6 * k + (k + 3) % 6] = 1.0; } // swap the halves
/// let layer = LieCouplingParameters {
///     mixing, frequencies: vec![1.0, -2.0, 0.5], phases: vec![0.3],
///     weights: vec![0.1, -0.2, 0.05], linear: vec![0.1, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, -0.1],
/// };
/// let ds = LieFlowDs::new(LieFlowParameters {
///     attractor: vec![0.0; 6], scales: vec![0.2, 0.2, 0.2, 1.0, 1.0, 1.0], layers: vec![layer], rate: 0.5,
/// })?;
/// let x = Vector6::new(0.1, -0.05, 0.2, 0.3, 0.0, -0.4);
/// let psi = ds.bijection();
/// assert!((psi.inverse(&psi.forward(&x)) - x).norm() < 1e-14);
/// // The flow leaves x along the field and reaches the goal.
/// let dt = 1e-6;
/// assert!(((ds.flow(&x, dt) - x) / dt - ds.velocity(&x)).norm() < 1e-5);
/// assert!(ds.flow(&x, 60.0).norm() < 1e-9);
/// # Ok::<(), ds_models::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct LieFlowDs {
    bijection: LieBijection,
    rate: f64,
    certificate: StabilityCertificate<6>,
}

impl LieFlowDs {
    /// Builds psi and the certificate; rejects bad weights ([`LieBijection::new`]) and a
    /// non-positive or non-finite rate.
    pub fn new(parameters: LieFlowParameters) -> Result<Self, Error> {
        crate::check_positive(&[("LieFlow decay rate alpha", parameters.rate)])?;
        let rate = parameters.rate;
        let bijection = LieBijection::new(parameters)?;
        let l_inv = bijection.inverse_lipschitz();
        let lyapunov = LieFlowLyapunov {
            bijection: bijection.clone(),
        };
        let certificate = StabilityCertificate::learned(
            *bijection.attractor(),
            Arc::new(lyapunov),
            2.0 * rate,
            1.0 / (l_inv * l_inv),
        )?;
        Ok(Self {
            bijection,
            rate,
            certificate,
        })
    }

    /// The weights.
    pub fn parameters(&self) -> &LieFlowParameters {
        self.bijection.parameters()
    }

    /// psi.
    pub fn bijection(&self) -> &LieBijection {
        &self.bijection
    }

    /// alpha (1/s).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The latent rollout y0 e^{-alpha tau}.
    pub fn latent_flow(&self, y0: &Vector6<f64>, tau: f64) -> Vector6<f64> {
        y0 * (-self.rate * tau).exp()
    }

    /// The closed-form rollout x_hat(tau) = psi^-1(e^{-alpha tau} psi(x_hat_0)) (tau >= 0, s).
    pub fn flow(&self, x: &Vector6<f64>, tau: f64) -> Vector6<f64> {
        self.bijection
            .inverse(&self.latent_flow(&self.bijection.forward(x), tau))
    }

    #[inline]
    fn velocity_real<T: Real>(&self, x: &[T; 6]) -> [T; 6] {
        let (phi, inputs) = self
            .bijection
            .chain_with_inputs(self.bijection.normalise(x));
        let v: [T; 6] =
            std::array::from_fn(|k| (phi[k] + (-self.bijection.offset[k])) * (-self.rate));
        self.bijection.pull_back(&inputs, v)
    }
}

impl DynamicalSystem<6> for LieFlowDs {
    fn velocity(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let x: [f64; 6] = std::array::from_fn(|k| x[k]);
        Vector6::from(self.velocity_real(&x))
    }

    fn jacobian(&self, x: &Vector6<f64>) -> Matrix6<f64> {
        self.velocity_and_jacobian(x).1
    }

    fn velocity_and_jacobian(&self, x: &Vector6<f64>) -> (Vector6<f64>, Matrix6<f64>) {
        let x: [f64; 6] = std::array::from_fn(|k| x[k]);
        let f = self.velocity_real(&Dual::<6>::variables(&x));
        (
            Vector6::from_fn(|r, _| f[r].value),
            Matrix6::from_fn(|r, c| f[r].tangent[c]),
        )
    }

    fn attractor(&self) -> &Vector6<f64> {
        self.bijection.attractor()
    }

    fn certificate(&self) -> &StabilityCertificate<6> {
        &self.certificate
    }
}
