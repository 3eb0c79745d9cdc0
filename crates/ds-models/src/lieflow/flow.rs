//! The closed-form flow of the LieFlow DS as a [`Flow`]: the sensitivity, the window bounds the
//! minimum search certifies with, and the time scale (docs/math.md, "LieFlow flow and window
//! bounds").

use super::{shear_norm, LieBijection, LieFlowDs, MAX_LIE_LAYERS, ORTHOGONALITY_TOLERANCE};
use crate::{Flow, FlowWindow};
use nalgebra::{Matrix6, Vector6};
use std::ops::ControlFlow;

/// The flow's time scale in units of 1 / alpha ([`Flow::time_scale`]).
const TIME_SCALE_FRACTION: f64 = 0.125;

/// Relative slack on every window bound, for the rounding of psi(y) and of the bounds.
const ROUNDING: f64 = 1e-9;

impl LieBijection {
    /// Bounds (L, M) of ||D psi^-1|| and of the second derivative, ||D^2 psi^-1(u)[v, v]|| <=
    /// M ||v||^2, over the latent ball B(`centre`, `radius`) (docs/math.md, "LieFlow flow and
    /// window bounds").
    /// The ball is pushed through the inverse layers h_k(w) = Q_k^T (a - t_k(b), b), last layer
    /// first: on a ball of radius r around w_c,
    /// ||T_k'(b)|| <= g = min(||T_k'(b_c)||_F + K_k r, G_k) with K_k = sum_j ||w_j|| ||omega_j||^2
    /// (the Lipschitz constant of T_k'), so h_k is L_k = (1 + 3 tol) (g + sqrt(g^2 + 4)) / 2
    /// Lipschitz there and maps the ball into B(h_k(w_c), L_k r); ||D^2 h_k|| <= (1 + 3 tol) K_k,
    /// and a composition h o g has ||D^2(h o g)|| <= M_h L_g^2 + L_h M_g. Both are multiplied by
    /// max S and rounded up by a relative 1e-9. NaN for a non-finite centre.
    pub fn inverse_bounds_on_ball(&self, centre: &Vector6<f64>, radius: f64) -> (f64, f64) {
        let q = 1.0 + 3.0 * ORTHOGONALITY_TOLERANCE;
        let mut z: [f64; 6] = std::array::from_fn(|k| centre[k] + self.offset[k]);
        // Rounding of the pushed centres, as an absolute widening of the ball.
        let mut r = radius.max(0.0) + 1e-12 * (1.0 + centre.norm());
        let (mut l, mut m) = (1.0f64, 0.0f64);
        for layer in self.layers.iter().rev() {
            let b = [z[3], z[4], z[5]];
            let mut tp = layer.linear;
            let mut k_sum = 0.0;
            for ((om, &be), w) in layer
                .frequencies
                .iter()
                .zip(&layer.phases)
                .zip(&layer.weights)
            {
                let arg = b[0] * om[0] + b[1] * om[1] + b[2] * om[2] + be;
                let s = arg.sin();
                for (row, wr) in tp.iter_mut().zip(w) {
                    for (entry, oc) in row.iter_mut().zip(om) {
                        *entry -= wr * s * oc;
                    }
                }
                let o2 = om[0] * om[0] + om[1] * om[1] + om[2] * om[2];
                k_sum += (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() * o2;
            }
            let frobenius = tp.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            let g = (frobenius + k_sum * r).min(layer.slope_bound);
            let lh = q * shear_norm(g);
            let mh = q * k_sum;
            m = mh * l * l + lh * m;
            l *= lh;
            r *= lh;
            let t = layer.shift(&b);
            for i in 0..3 {
                z[i] -= t[i];
            }
            z = layer.unmix(&z);
        }
        let max = self.scales.iter().copied().fold(0.0, f64::max);
        let slack = 1.0 + ROUNDING;
        (max * l * slack, max * m * slack)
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
    /// The window bounds from the latent start u0 = psi(y) (docs/math.md, "LieFlow flow and
    /// window bounds").
    #[inline]
    fn window_of_latent(&self, u0: &Vector6<f64>, width: f64) -> FlowWindow {
        let alpha = self.rate;
        let n = u0.norm();
        // 1 - e^{-alpha w}, without cancellation for small widths: the latent segment
        // [e^{-alpha w} u0, u0] lies in the ball of this radius around u0.
        let reach = n * -(-alpha * width.max(0.0)).exp_m1();
        let (l, m) = self.bijection.inverse_bounds_on_ball(u0, reach);
        let slack = 1.0 + ROUNDING;
        FlowWindow {
            radius: l * reach * slack,
            speed: alpha * l * n * slack,
            acceleration: alpha * alpha * n * (m * n + l) * slack,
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

    /// For 0 <= s <= w, with u0 = psi(y), n = ||u0||, the path is x(s) = psi^-1(u(s)),
    /// u(s) = e^{-alpha s} u0, inside the latent ball B(u0, rho), rho = n (1 - e^{-alpha w}); with
    /// (L, M) [`LieBijection::inverse_bounds_on_ball`] of that ball: radius L rho, speed
    /// alpha L n, acceleration alpha^2 n (M n + L) (docs/math.md, "LieFlow flow and window
    /// bounds"); each raised
    /// by a relative 1e-9 for rounding. NaN at a non-finite y (so never read as certified).
    fn window(&self, y: &Vector6<f64>, width: f64) -> FlowWindow {
        self.window_of_latent(&self.bijection.forward(y), width)
    }

    /// 1 / (8 alpha): over that time the latent state shrinks by at most e^{-1/8} (12%), so the
    /// window bounds, taken at an interval's start, overstate the motion of its end by little,
    /// and an interval's bend bound (dominated by the second-derivative term, which is loose)
    /// leaves the search few marching steps per interval (docs/math.md, "LieFlow flow and window
    /// bounds").
    fn time_scale(&self) -> f64 {
        TIME_SCALE_FRACTION / self.rate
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
