//! The closed-form flow of the LieFlow DS as a [`Flow`]: the sensitivity, the window bounds the
//! minimum search certifies with, and the time scale (docs/math.md, "SE(3) LieFlow: flow,
//! sensitivity and window bounds").

use super::{shear_norm, LieBijection, LieFlowDs, MAX_LIE_LAYERS, ORTHOGONALITY_TOLERANCE};
use crate::{Flow, FlowWindow};
use nalgebra::{Matrix6, Vector6};
use std::ops::ControlFlow;

/// Relative slack on every window bound, for the rounding of psi(y) and of the bounds.
const ROUNDING: f64 = 1e-9;

impl LieBijection {
    /// A global bound M of the second derivative of psi^-1: ||D^2 psi^-1(y)[v, v]|| <= M ||v||^2
    /// for every y and v (docs/math.md, "SE(3) LieFlow: flow, sensitivity and window bounds").
    /// psi^-1 applies the inverse layers h_k(w) = Q_k^T (a - t_k(b), b) from the last to the first,
    /// then S; each has ||D h_k|| <= L_k = (1 + 3 tol) (G_k + sqrt(G_k^2 + 4)) / 2 and
    /// ||D^2 h_k[v, v]|| <= M_k ||v||^2, M_k = (1 + 3 tol) sum_j ||w_j|| ||omega_j||^2, and a
    /// composition h o g has ||D^2(h o g)|| <= M_h L_g^2 + L_h M_g. Rounded up by a relative
    /// 1e-12. Loops over every feature: compute it once.
    pub fn inverse_second_derivative_bound(&self) -> f64 {
        let q = 1.0 + 3.0 * ORTHOGONALITY_TOLERANCE;
        let norm3 = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let (mut l, mut m) = (1.0f64, 0.0f64);
        for layer in self.layers.iter().rev() {
            let lh = q * shear_norm(layer.slope_bound);
            let mh = q * layer
                .weights
                .iter()
                .zip(&layer.frequencies)
                .map(|(w, om)| {
                    let o = norm3(om);
                    norm3(w) * o * o
                })
                .sum::<f64>();
            m = mh * l * l + lh * m;
            l *= lh;
        }
        let max = self.scales.iter().copied().fold(0.0, f64::max);
        max * m * (1.0 + 1e-12)
    }

    /// psi^-1(y) with the conditioner input b_k of every layer at the point reached (the b half
    /// is left unchanged by the layer's shift, so the inverse pass sees the forward pass's
    /// inputs).
    #[inline]
    pub(super) fn inverse_with_inputs(
        &self,
        y: &Vector6<f64>,
    ) -> (Vector6<f64>, [[f64; 3]; MAX_LIE_LAYERS]) {
        let mut inputs = [[0.0; 3]; MAX_LIE_LAYERS];
        let mut z: [f64; 6] = std::array::from_fn(|k| y[k] + self.offset[k]);
        for (l, input) in self.layers.iter().zip(inputs.iter_mut()).rev() {
            *input = [z[3], z[4], z[5]];
            let t = l.shift(input);
            for r in 0..3 {
                z[r] -= t[r];
            }
            z = l.unmix(&z);
        }
        (
            Vector6::from_fn(|k, _| self.attractor[k] + self.scales[k] * z[k]),
            inputs,
        )
    }
}

impl LieFlowDs {
    /// The latent start psi(x) and its norm's window bounds (docs/math.md, "SE(3) LieFlow:
    /// flow, sensitivity and window bounds").
    #[inline]
    fn window_of_latent(&self, latent_norm: f64, width: f64) -> FlowWindow {
        let l_inv = self.bijection.inverse_lipschitz();
        let alpha = self.rate;
        let n = latent_norm;
        // 1 - e^{-alpha w}, without cancellation for small widths.
        let shrink = -(-alpha * width.max(0.0)).exp_m1();
        let slack = 1.0 + ROUNDING;
        FlowWindow {
            radius: l_inv * n * shrink * slack,
            speed: alpha * l_inv * n * slack,
            acceleration: alpha * alpha * n * (self.inverse_curvature * n + l_inv) * slack,
        }
    }
}

impl Flow<6> for LieFlowDs {
    /// x_hat(tau) = psi^-1(e^{-alpha tau} psi(x_hat)), exact to the rounding of psi and psi^-1.
    fn flow(&self, x: &Vector6<f64>, tau: f64) -> Vector6<f64> {
        LieFlowDs::flow(self, x, tau)
    }

    fn sensitivity(&self, x: &Vector6<f64>, tau: f64) -> Matrix6<f64> {
        self.flow_and_sensitivity(x, tau).1
    }

    /// phi_tau(x) and S(tau) = J_psi(phi_tau x)^-1 e^{-alpha tau} J_psi(x), exact: psi(phi_tau x)
    /// = e^{-alpha tau} psi(x) differentiated in x. J_psi(x) comes from one forward-mode pass,
    /// J_psi^-1 from the layer-by-layer pull-back at the conditioner inputs of the inverse pass.
    fn flow_and_sensitivity(&self, x: &Vector6<f64>, tau: f64) -> (Vector6<f64>, Matrix6<f64>) {
        let (y0, j0) = self.bijection.forward_with_jacobian(x);
        let decay = (-self.rate * tau).exp();
        let (xt, inputs) = self.bijection.inverse_with_inputs(&(y0 * decay));
        let mut s = Matrix6::zeros();
        for c in 0..6 {
            let v: [f64; 6] = std::array::from_fn(|r| decay * j0[(r, c)]);
            let col = self.bijection.pull_back(&inputs, v);
            for r in 0..6 {
                s[(r, c)] = col[r];
            }
        }
        (xt, s)
    }

    /// For 0 <= s <= w, with n = ||psi(y)|| and L_inv the inverse Lipschitz bound, the path is
    /// x(s) = psi^-1(u(s)), u(s) = e^{-alpha s} psi(y): radius L_inv n (1 - e^{-alpha w}),
    /// speed alpha L_inv n, acceleration alpha^2 n (M n + L_inv) with M
    /// [`LieBijection::inverse_second_derivative_bound`] (docs/math.md, "SE(3) LieFlow: flow,
    /// sensitivity and window bounds"); each raised by a relative 1e-9 for rounding. NaN at a
    /// non-finite y (so never read as certified).
    fn window(&self, y: &Vector6<f64>, width: f64) -> FlowWindow {
        self.window_of_latent(self.bijection.forward(y).norm(), width)
    }

    /// 1 / alpha: over that time the latent state shrinks by the factor e, so the window
    /// bounds, taken at an interval's start, overstate the motion of its end by at most that
    /// factor (docs/math.md, "SE(3) LieFlow: flow, sensitivity and window bounds").
    fn time_scale(&self) -> f64 {
        1.0 / self.rate
    }

    /// psi(x) once, then psi^-1 of each latent sample: half the work of a flow per sample.
    fn sample_flow(
        &self,
        x: &Vector6<f64>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &Vector6<f64>) -> ControlFlow<()>,
    ) {
        let y0 = self.bijection.forward(x);
        for k in 0..count {
            let xt = if k == 0 {
                *x
            } else {
                self.bijection
                    .inverse(&self.latent_flow(&y0, k as f64 * step))
            };
            if visit(k, &xt).is_break() {
                return;
            }
        }
    }
}
