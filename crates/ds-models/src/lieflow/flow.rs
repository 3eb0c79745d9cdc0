//! The closed-form flow of the LieFlow DS as a [`Flow`]: the sensitivity, the window bounds the
//! minimum search certifies with, and the time scale (docs/math.md, "LieFlow flow and window
//! bounds").

use super::{shear_norm, LieBijection, LieFlowDs, MAX_LIE_LAYERS, ORTHOGONALITY_TOLERANCE};
use crate::{Flow, FlowWindow, RolloutOrigin, RolloutPoint, ROLLOUT_DATA};
use nalgebra::{Matrix6, Vector6};
use std::ops::ControlFlow;

/// The flow's time scale in units of 1 / alpha ([`Flow::time_scale`]).
const TIME_SCALE_FRACTION: f64 = 0.125;

/// The layers whose local norms a rollout point keeps: its data holds their slopes, then their
/// curvatures.
const LOCAL_LAYERS: usize = ROLLOUT_DATA / 2;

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
    /// Lipschitz there and maps the ball into B(h_k(w_c), L_k r); ||D^2 h_k|| <= (1 + 3 tol) c
    /// with c = min(||A_k(b_c)||_F + J_k r, K_k), A_k(b) = sum_j w_j cos(omega_j . b + beta_j)
    /// omega_j omega_j^T (a 3 x 3 x 3 tensor, D^2 t_k(b)[v, v] = -A_k(b)[v, v]) and
    /// J_k = sum_j ||w_j|| ||omega_j||^3 its Lipschitz constant; a composition h o g has
    /// ||D^2(h o g)|| <= M_h L_g^2 + L_h M_g. Both are multiplied by max S and rounded up by a
    /// relative 1e-9. NaN for a non-finite centre.
    pub fn inverse_bounds_on_ball(&self, centre: &Vector6<f64>, radius: f64) -> (f64, f64) {
        let mut columns = [];
        let (_, local) = self.inverse_pass(centre, &mut columns);
        self.inverse_bounds_from_local(centre, &local, radius)
    }

    /// [`LieBijection::inverse_bounds_on_ball`] from the local norms ([`LayerNorms`], indexed
    /// by layer) at the conditioner inputs of the inverse pass from `centre`, as
    /// [`LieBijection::inverse_pass`] returns them: no pass of its own.
    pub(super) fn inverse_bounds_from_local(
        &self,
        centre: &Vector6<f64>,
        local: &LayerNorms,
        radius: f64,
    ) -> (f64, f64) {
        let q = 1.0 + 3.0 * ORTHOGONALITY_TOLERANCE;
        // Rounding of the pushed centres, as an absolute widening of the ball.
        let mut r = radius.max(0.0) + 1e-12 * (1.0 + centre.norm());
        let (mut l, mut m) = (1.0f64, 0.0f64);
        for ((layer, &slope), &curvature) in self
            .layers
            .iter()
            .zip(&local.slopes)
            .zip(&local.curvatures)
            .rev()
        {
            let g = (slope + layer.bend_bound * r).min(layer.slope_bound);
            let lh = q * shear_norm(g);
            let mh = q * (curvature + layer.twist_bound * r).min(layer.bend_bound);
            m = mh * l * l + lh * m;
            l *= lh;
            r *= lh;
        }
        let max = self.scales.iter().copied().fold(0.0, f64::max);
        let slack = 1.0 + ROUNDING;
        (max * l * slack, max * m * slack)
    }

    /// One inverse pass from the latent point `u`: psi^-1(u), each column v of `columns`
    /// replaced by its pull-back S J_Phi^-1 v there (J_psi(psi^-1(u))^-1 v), and
    /// ||T_k'(b_k)||_F of every layer k at its conditioner input b_k (indexed by layer). Each
    /// layer evaluates one sin_cos per feature and T_k'(b_k) once, for the shift, the slope and
    /// every column (docs/math.md, "LieFlow flow and window bounds").
    #[inline]
    pub(super) fn inverse_pass<const C: usize>(
        &self,
        u: &Vector6<f64>,
        columns: &mut [[f64; 6]; C],
    ) -> (Vector6<f64>, LayerNorms) {
        let mut local = LayerNorms {
            slopes: [0.0; MAX_LIE_LAYERS],
            curvatures: [0.0; MAX_LIE_LAYERS],
        };
        let mut z: [f64; 6] = std::array::from_fn(|k| u[k] + self.offset[k]);
        for ((layer, slope), curvature) in self
            .layers
            .iter()
            .zip(local.slopes.iter_mut())
            .zip(local.curvatures.iter_mut())
            .rev()
        {
            let b = [z[3], z[4], z[5]];
            let mut t = [0.0; 3];
            for (r, tr) in t.iter_mut().enumerate() {
                let c = &layer.linear[r];
                *tr = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
            }
            let mut tp = layer.linear;
            let mut tensor = [[0.0; 6]; 3];
            for (((om, &be), w), outer) in layer
                .frequencies
                .iter()
                .zip(&layer.phases)
                .zip(&layer.weights)
                .zip(&layer.outer)
            {
                let arg = b[0] * om[0] + b[1] * om[1] + b[2] * om[2] + be;
                let (sin, cos) = arg.sin_cos();
                for r in 0..3 {
                    t[r] += cos * w[r];
                    let ws = w[r] * sin;
                    for (entry, oc) in tp[r].iter_mut().zip(om) {
                        *entry -= ws * oc;
                    }
                    let wc = w[r] * cos;
                    for (entry, o) in tensor[r].iter_mut().zip(outer) {
                        *entry += wc * o;
                    }
                }
            }
            *slope = tp.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            // ||A(b)||_F: the off-diagonal entries (xy, xz, yz) count twice.
            *curvature = tensor
                .iter()
                .map(|a| {
                    a[0] * a[0]
                        + a[1] * a[1]
                        + a[2] * a[2]
                        + 2.0 * (a[3] * a[3] + a[4] * a[4] + a[5] * a[5])
                })
                .sum::<f64>()
                .sqrt();
            for i in 0..3 {
                z[i] -= t[i];
            }
            z = layer.unmix(&z);
            for v in columns.iter_mut() {
                let vb = [v[3], v[4], v[5]];
                for (vi, row) in v.iter_mut().zip(&tp) {
                    *vi -= row[0] * vb[0] + row[1] * vb[1] + row[2] * vb[2];
                }
                *v = layer.unmix(v);
            }
        }
        for v in columns.iter_mut() {
            for (vk, s) in v.iter_mut().zip(&self.scales) {
                *vk *= s;
            }
        }
        (
            Vector6::from_fn(|k, _| self.attractor[k] + self.scales[k] * z[k]),
            local,
        )
    }
}

/// The local norms of each coupling layer at the conditioner input b_k of an inverse pass
/// (indexed by layer): ||T_k'(b_k)||_F and ||A_k(b_k)||_F (see
/// [`LieBijection::inverse_bounds_on_ball`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct LayerNorms {
    pub(super) slopes: [f64; MAX_LIE_LAYERS],
    pub(super) curvatures: [f64; MAX_LIE_LAYERS],
}

/// The least f32 at or above v (+infinity above the f32 range, NaN stays NaN): a slope kept in a
/// rollout point's single-precision data stays an upper bound.
#[inline]
fn round_up_to_f32(v: f64) -> f32 {
    let r = v as f32;
    if f64::from(r) < v {
        r.next_up()
    } else {
        r
    }
}

impl LieFlowDs {
    /// The window bounds from the latent start u0 = psi(y), with the local norms of the inverse
    /// pass from u0 (docs/math.md, "LieFlow flow and window bounds").
    #[inline]
    fn window_of_latent(&self, u0: &Vector6<f64>, local: &LayerNorms, width: f64) -> FlowWindow {
        let alpha = self.rate;
        let n = u0.norm();
        // 1 - e^{-alpha w}, without cancellation for small widths: the latent segment
        // [e^{-alpha w} u0, u0] lies in the ball of this radius around u0.
        let reach = n * -(-alpha * width.max(0.0)).exp_m1();
        let (l, m) = self.bijection.inverse_bounds_from_local(u0, local, reach);
        let slack = 1.0 + ROUNDING;
        FlowWindow {
            radius: l * reach * slack,
            speed: alpha * l * n * slack,
            acceleration: alpha * alpha * n * (m * n + l) * slack,
        }
    }

    /// phi_tau(x) and S(tau) = J_psi(phi_tau x)^-1 e^{-alpha tau} J_psi(x) from y0 = psi(x) and
    /// J_psi(x): one inverse pass pulls the six columns back.
    #[inline]
    fn sensitivity_from(
        &self,
        y0: &Vector6<f64>,
        j0: &Matrix6<f64>,
        tau: f64,
    ) -> (Vector6<f64>, Matrix6<f64>) {
        let decay = (-self.rate * tau).exp();
        let mut columns: [[f64; 6]; 6] =
            std::array::from_fn(|c| std::array::from_fn(|r| decay * j0[(r, c)]));
        let (xt, _) = self.bijection.inverse_pass(&(y0 * decay), &mut columns);
        (xt, Matrix6::from_fn(|r, c| columns[c][r]))
    }

    /// The latent point e^{-alpha tau} psi(x) of the rollout from `origin` at tau.
    #[inline]
    fn latent_at(&self, origin: &RolloutOrigin<6>, tau: f64) -> Vector6<f64> {
        origin.coordinates * (-self.rate * tau).exp()
    }

    /// The rollout point at the latent point u = e^{-alpha tau} psi(x): one inverse pass gives
    /// the state, the velocity J_psi^-1 (-alpha u) and the local norms of the first
    /// [`LOCAL_LAYERS`] layers, rounded up to single precision (docs/math.md, "LieFlow flow and
    /// window bounds"). At tau = 0 the state is x itself.
    #[inline]
    fn point_at_latent(
        &self,
        origin: &RolloutOrigin<6>,
        u: &Vector6<f64>,
        tau: f64,
    ) -> RolloutPoint<6> {
        let mut columns = [std::array::from_fn(|k| -self.rate * u[k])];
        let (state, local) = self.bijection.inverse_pass(u, &mut columns);
        let mut data = [0.0; ROLLOUT_DATA];
        let (slopes, curvatures) = data.split_at_mut(LOCAL_LAYERS);
        for (d, &s) in slopes.iter_mut().zip(&local.slopes) {
            *d = round_up_to_f32(s);
        }
        for (d, &c) in curvatures.iter_mut().zip(&local.curvatures) {
            *d = round_up_to_f32(c);
        }
        RolloutPoint {
            time: tau,
            state: if tau == 0.0 { origin.state } else { state },
            velocity: Vector6::from(columns[0]),
            data,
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
        self.sensitivity_from(&y0, &j0, tau)
    }

    /// For 0 <= s <= w, with u0 = psi(y), n = ||u0||, the path is x(s) = psi^-1(u(s)),
    /// u(s) = e^{-alpha s} u0, inside the latent ball B(u0, rho), rho = n (1 - e^{-alpha w}); with
    /// (L, M) [`LieBijection::inverse_bounds_on_ball`] of that ball: radius L rho, speed
    /// alpha L n, acceleration alpha^2 n (M n + L) (docs/math.md, "LieFlow flow and window
    /// bounds"); each raised
    /// by a relative 1e-9 for rounding. NaN at a non-finite y (so never read as certified).
    fn window(&self, y: &Vector6<f64>, width: f64) -> FlowWindow {
        let u0 = self.bijection.forward(y);
        let mut columns = [];
        let (_, local) = self.bijection.inverse_pass(&u0, &mut columns);
        self.window_of_latent(&u0, &local, width)
    }

    /// 1 / (8 alpha): over that time the latent state shrinks by at most e^{-1/8} (12%), so the
    /// window bounds, taken at an interval's start, overstate the motion of its end by little,
    /// and an interval's bend bound (dominated by the second-derivative term, which is loose)
    /// leaves the search few marching steps per interval (docs/math.md, "LieFlow flow and window
    /// bounds").
    fn time_scale(&self) -> f64 {
        TIME_SCALE_FRACTION / self.rate
    }

    /// psi(x) (and J_psi(x) with `jacobian`), once per rollout.
    fn rollout_origin(&self, x: &Vector6<f64>, jacobian: bool) -> RolloutOrigin<6> {
        let (coordinates, jacobian) = if jacobian {
            let (y, j) = self.bijection.forward_with_jacobian(x);
            (y, Some(j))
        } else {
            (self.bijection.forward(x), None)
        };
        RolloutOrigin {
            state: *x,
            coordinates,
            jacobian,
        }
    }

    /// From the latent point e^{-alpha tau} psi(x) (`from` is not needed): one inverse pass.
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<6>,
        from: &RolloutPoint<6>,
        tau: f64,
    ) -> RolloutPoint<6> {
        let _ = from;
        self.point_at_latent(origin, &self.latent_at(origin, tau), tau)
    }

    /// [`Flow::window`]'s bounds from the point's latent state and its local norms: no pass.
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<6>,
        point: &RolloutPoint<6>,
        width: f64,
    ) -> FlowWindow {
        // Layers past the point's data: their global bounds G_k >= ||T_k'(b)||_F and
        // K_k >= ||A_k(b)||_F.
        let mut local = LayerNorms {
            slopes: [0.0; MAX_LIE_LAYERS],
            curvatures: [0.0; MAX_LIE_LAYERS],
        };
        for (k, layer) in self.bijection.layers.iter().enumerate() {
            if k < LOCAL_LAYERS {
                local.slopes[k] = f64::from(point.data[k]);
                local.curvatures[k] = f64::from(point.data[LOCAL_LAYERS + k]);
            } else {
                local.slopes[k] = layer.slope_bound;
                local.curvatures[k] = layer.bend_bound;
            }
        }
        self.window_of_latent(&self.latent_at(origin, point.time), &local, width)
    }

    /// With the origin's J_psi(x): one inverse pass for the six columns.
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<6>,
        point: &RolloutPoint<6>,
    ) -> Matrix6<f64> {
        match &origin.jacobian {
            Some(j0) => self.sensitivity_from(&origin.coordinates, j0, point.time).1,
            None => self.sensitivity(&origin.state, point.time),
        }
    }

    /// ||e^{-alpha tau} psi(x)||^2 = V_L(phi_tau x), from the origin's latent point (no pass).
    fn rollout_lyapunov(&self, origin: &RolloutOrigin<6>, tau: f64, state: &Vector6<f64>) -> f64 {
        let _ = state;
        self.latent_at(origin, tau).norm_squared()
    }

    /// The window's radius over an unbounded width: the latent path from u = psi(y) is the
    /// segment (0, u], inside B(u, ||u||), so psi^-1 keeps it within L ||u|| of y with L the
    /// bound of ||D psi^-1|| on that ball (docs/math.md, "LieFlow flow and window bounds").
    fn rollout_future_radius(&self, origin: &RolloutOrigin<6>, point: &RolloutPoint<6>) -> f64 {
        self.rollout_window(origin, point, f64::INFINITY).radius
    }

    /// psi(x) once (the origin), then one inverse pass per sample.
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<6>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<6>) -> ControlFlow<()>,
    ) {
        for k in 0..count {
            let tau = k as f64 * step;
            let point =
                self.point_at_latent(origin, &self.latent_flow(&origin.coordinates, tau), tau);
            if visit(k, &point).is_break() {
                return;
            }
        }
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
