//! The closed-form flow of the LieFlow DS as a [`Flow`]: the sensitivity, the window bounds the
//! minimum search certifies with, and the time scale (docs/math.md, "LieFlow flow and window
//! bounds").

use super::trig::sin_cos_block;
use super::{
    norm3, shear_norm, LieBijection, LieFlowDs, MAX_LIE_FEATURES, MAX_LIE_LAYERS,
    ORTHOGONALITY_TOLERANCE,
};
use crate::{Flow, FlowWindow, RolloutOrigin, RolloutPoint, ROLLOUT_DATA};
use nalgebra::{Matrix6, Vector6};
use std::ops::ControlFlow;

/// The flow's time scale in units of 1 / alpha ([`Flow::time_scale`]).
const TIME_SCALE_FRACTION: f64 = 0.125;

/// The layers whose local norms a rollout point keeps: its data holds their slopes, their
/// curvatures, the path tangent's and second derivative's norms at their inputs, then the norm of
/// the path's second derivative ([`PathNorms`]).
const LOCAL_LAYERS: usize = (ROLLOUT_DATA - 1) / 4;

/// Relative slack on every window bound, for the rounding of psi(y) and of the bounds.
const ROUNDING: f64 = 1e-9;

impl LieBijection {
    /// The latent error 1e-12 (1 + ||u|| + ||Phi(0)||) that the bounds allow for the inverse
    /// pass's rounding at a latent point of norm `latent_norm`: the pass computes from
    /// u + Phi(0), so its states carry an absolute error of a few ulps of that, thousands of
    /// times below this (docs/math.md, "Path bounds").
    #[inline]
    fn rounding(&self, latent_norm: f64) -> f64 {
        1e-12 * (1.0 + latent_norm + self.offset_norm)
    }

    /// Bounds (L, M) of ||D psi^-1|| and of the second derivative, ||D^2 psi^-1(u)[v, v]|| <=
    /// M ||v||^2, over the latent ball B(`centre`, `radius`) (docs/math.md, "LieFlow flow and
    /// window bounds").
    /// The ball is pushed through the inverse layers h_k(w) = Q_k^T (a - t_k(b), b), last layer
    /// first: on a ball of radius r around w_c,
    /// ||T_k'(b)|| <= g = min(||T_k'(b_c)||_F + min(kappa r + J_k r^2 / 2, K_k r), G_k) with
    /// kappa = ||A_k(b_c)||_F (below) and K_k = sum_j ||w_j|| ||omega_j||^2 (the Lipschitz
    /// constant of T_k'; see `Layer::slope_change`), so h_k is L_k = (1 + 3 tol) (g + sqrt(g^2 + 4)) / 2
    /// Lipschitz there and maps the ball into B(h_k(w_c), L_k r); ||D^2 h_k|| <= (1 + 3 tol) c
    /// with c = min(||A_k(b_c)||_F + J_k r, K_k), A_k(b) = sum_j w_j cos(omega_j . b + beta_j)
    /// omega_j omega_j^T (a 3 x 3 x 3 tensor, D^2 t_k(b)[v, v] = -A_k(b)[v, v]) and
    /// J_k = sum_j ||w_j|| ||omega_j||^3 its Lipschitz constant; a composition h o g has
    /// ||D^2(h o g)|| <= M_h L_g^2 + L_h M_g. Both are multiplied by max S and rounded up by a
    /// relative 1e-9. NaN for a non-finite centre.
    pub fn inverse_bounds_on_ball(&self, centre: &Vector6<f64>, radius: f64) -> (f64, f64) {
        let mut columns = [];
        let (_, local) = self.inverse_pass(centre, &mut columns, false);
        let bounds = self.inverse_bounds_from_local(centre, &local, radius, f64::INFINITY);
        (bounds.lipschitz, bounds.second)
    }

    /// [`LieBijection::inverse_bounds_on_ball`] from the local norms ([`LayerNorms`], indexed
    /// by layer) at the conditioner inputs of the inverse pass from `centre`, as
    /// [`LieBijection::inverse_pass`] returns them: no pass of its own. Where the norms carry the
    /// path ([`PathNorms`]), also how far the path's tangent and second derivative can move
    /// along the latent segment {lambda centre} for 1 - lambda in [0, `span` alpha] (which lies
    /// in the ball; `span` in seconds, +infinity for the ball alone), whose image at each layer
    /// is within `span` times the tangent's bound of the centre's (docs/math.md, "LieFlow flow
    /// and window bounds", "Path bounds").
    pub(super) fn inverse_bounds_from_local(
        &self,
        centre: &Vector6<f64>,
        local: &LayerNorms,
        radius: f64,
        span: f64,
    ) -> BallBounds {
        let q = 1.0 + 3.0 * ORTHOGONALITY_TOLERANCE;
        // Rounding of the pushed centres, as an absolute widening of the ball.
        let widening = self.rounding(centre.norm());
        // A NaN radius is read as the whole space (the global bounds), never as a point.
        let radius = if radius.is_nan() {
            f64::INFINITY
        } else {
            radius.max(0.0)
        };
        let mut r = radius + widening;
        let (mut l, mut m) = (1.0f64, 0.0f64);
        // rho_t, rho_s: how far the tangent D psi^-1 v and the second derivative
        // D^2 psi^-1 [v, v] along the path direction v can be from their values at the centre.
        let (mut rho_t, mut rho_s) = (0.0f64, 0.0f64);
        for (k, layer) in self.layers.iter().enumerate().rev() {
            let (slope, curvature) = (local.slopes[k], local.curvatures[k]);
            let g = (slope + layer.slope_change(curvature, r)).min(layer.slope_bound);
            let lh = q * shear_norm(g);
            let c = (curvature + layer.twist_bound * r).min(layer.bend_bound);
            let mh = q * c;
            if let Some(path) = &local.path {
                let (tb, sb) = (path.tangents[k], path.seconds[k]);
                // The segment's conditioner inputs b lie within rs of b_c: the ball's radius,
                // or the segment's length in b, span (||v_b|| + rho_t) (`min` drops a NaN, so a
                // NaN never tightens).
                let rs = (span * (tb + rho_t) + widening).min(r);
                let change = layer.slope_change(curvature, rs);
                let gs = (slope + change).min(layer.slope_bound);
                let ls = q * shear_norm(gs);
                let cs = (curvature + layer.twist_bound * rs).min(layer.bend_bound);
                // ||T'(b) - T'(b_c)||_F and ||A(b) - A(b_c)||_F there.
                let dt = change.min(slope + gs);
                let da = (layer.twist_bound * rs).min(curvature + cs);
                let wide = tb + rho_t;
                rho_s =
                    ls * rho_s + q * (dt * sb + da * wide * wide + curvature * rho_t * (tb + wide));
                rho_t = ls * rho_t + q * dt * tb;
            }
            m = mh * l * l + lh * m;
            l *= lh;
            r *= lh;
        }
        let max = self.scales.iter().copied().fold(0.0, f64::max);
        let slack = 1.0 + ROUNDING;
        BallBounds {
            lipschitz: max * l * slack,
            second: max * m * slack,
            path: local
                .path
                .map(|_| (max * rho_t * slack, max * rho_s * slack)),
        }
    }

    /// One inverse pass from the latent point `u`: psi^-1(u), each column v of `columns`
    /// replaced by its pull-back S J_Phi^-1 v there (J_psi(psi^-1(u))^-1 v), and
    /// ||T_k'(b_k)||_F and a bound of ||A_k(b_k)||_F,
    /// kappa_k = sqrt(sum_r (sum_j |w_jr cos_j| ||omega_j||^2)^2), of every layer k at its
    /// conditioner input b_k (indexed by layer). With `along`, the first column is the path's direction v and the pass also
    /// carries the path's second derivative D^2 Phi^-1 [v, v] ([`PathNorms`]). Each layer
    /// evaluates one sin_cos per feature and T_k'(b_k) once, for the shift, the slope and every
    /// column (docs/math.md, "LieFlow flow and window bounds").
    #[inline]
    pub(super) fn inverse_pass<const C: usize>(
        &self,
        u: &Vector6<f64>,
        columns: &mut [[f64; 6]; C],
        along: bool,
    ) -> (Vector6<f64>, LayerNorms) {
        let along = along && C > 0;
        let mut local = LayerNorms {
            slopes: [0.0; MAX_LIE_LAYERS],
            curvatures: [0.0; MAX_LIE_LAYERS],
            path: None,
        };
        let mut path = PathNorms {
            tangents: [0.0; MAX_LIE_LAYERS],
            seconds: [0.0; MAX_LIE_LAYERS],
            speed: 0.0,
            second: 0.0,
        };
        // D^2 Phi^-1 [v, v] so far: zero at the latent input.
        let mut second = [0.0f64; 6];
        let mut z: [f64; 6] = std::array::from_fn(|k| u[k] + self.offset[k]);
        // Per-feature scratch, reused by every layer (each reads only the entries it wrote).
        let mut args = [0.0; MAX_LIE_FEATURES];
        let (mut sines, mut cosines) = ([0.0; MAX_LIE_FEATURES], [0.0; MAX_LIE_FEATURES]);
        let mut cos_dv2 = [0.0; MAX_LIE_FEATURES];
        for (k, layer) in self.layers.iter().enumerate().rev() {
            let b = [z[3], z[4], z[5]];
            let vb = match columns.first() {
                Some(v) if along => [v[3], v[4], v[5]],
                _ => [0.0; 3],
            };
            let sb = [second[3], second[4], second[5]];
            let mut t = [0.0; 3];
            for (r, tr) in t.iter_mut().enumerate() {
                let c = &layer.linear[r];
                *tr = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
            }
            let mut tp = layer.linear;
            let mut tensor_rows = [0.0; 3];
            // A(b)[v_b, v_b] = sum_j w_j cos(omega_j . b + beta_j) (omega_j . v_b)^2.
            let mut bent = [0.0; 3];
            let soa = &*layer.columns;
            let m = soa.padded.min(MAX_LIE_FEATURES);
            let [o0, o1, o2] = &soa.omega;
            for i in 0..m {
                args[i] = b[0] * o0[i] + b[1] * o1[i] + b[2] * o2[i] + soa.phase[i];
            }
            sin_cos_block(&args, m, &mut sines, &mut cosines);
            if along {
                for i in 0..m {
                    let dv = vb[0] * o0[i] + vb[1] * o1[i] + vb[2] * o2[i];
                    cos_dv2[i] = cosines[i] * dv * dv;
                }
            }
            for r in 0..3 {
                let w = &soa.weight[r];
                // Two features at a time, six sums in two lanes each: the shift's sum w cos,
                // A[v_b, v_b]'s sum w cos (omega . v_b)^2, the three sums w sin omega_c of T' and
                // sum |w cos| ||omega||^2 >= ||A_r||_F (A_r = sum w cos omega omega^T, row r of
                // the tensor; by the triangle inequality, ||omega omega^T||_F = ||omega||^2).
                let mut sums = [[0.0f64; 2]; 6];
                for pair in 0..m / 2 {
                    for lane in 0..2 {
                        let i = 2 * pair + lane;
                        let wc = w[i] * cosines[i];
                        let ws = w[i] * sines[i];
                        sums[0][lane] += wc;
                        sums[1][lane] += w[i] * cos_dv2[i];
                        for c in 0..3 {
                            sums[2 + c][lane] += ws * soa.omega[c][i];
                        }
                        sums[5][lane] += wc.abs() * soa.omega_squared[i];
                    }
                }
                let total = |q: usize| sums[q][0] + sums[q][1];
                t[r] += total(0);
                if along {
                    bent[r] = total(1);
                }
                for (c, entry) in tp[r].iter_mut().enumerate() {
                    *entry -= total(2 + c);
                }
                tensor_rows[r] = total(5);
            }
            local.slopes[k] = tp.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            // A bound of ||A(b)||_F = sqrt(sum_r ||A_r||_F^2).
            local.curvatures[k] = norm3(&tensor_rows);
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
            if along {
                // a <- a - t(b): D^2 a'[v, v] = D^2 a[v, v] - T'(b) D^2 b[v, v] + A(b)[v_b, v_b].
                path.tangents[k] = norm3(&vb);
                path.seconds[k] = norm3(&sb);
                for ((si, row), add) in second.iter_mut().zip(&tp).zip(bent) {
                    *si += add - (row[0] * sb[0] + row[1] * sb[1] + row[2] * sb[2]);
                }
                second = layer.unmix(&second);
            }
        }
        for v in columns.iter_mut() {
            for (vk, s) in v.iter_mut().zip(&self.scales) {
                *vk *= s;
            }
        }
        if along {
            path.speed = columns.first().map_or(0.0, |v| {
                norm3(&[v[0], v[1], v[2]]).hypot(norm3(&[v[3], v[4], v[5]]))
            });
            path.second = second
                .iter()
                .zip(&self.scales)
                .map(|(v, s)| (v * s) * (v * s))
                .sum::<f64>()
                .sqrt();
            local.path = Some(path);
        }
        (
            Vector6::from_fn(|k, _| self.attractor[k] + self.scales[k] * z[k]),
            local,
        )
    }
}

impl super::Layer {
    /// A bound of ||T'(b) - T'(b_c)||_F for ||b - b_c|| <= r, given kappa >= ||A(b_c)||_F: the
    /// derivative of T' in a direction d is the contraction A(b)[d], of norm at most
    /// ||A(b)||_F ||d|| <= (kappa + J ||b - b_c||) ||d||, so integrating along the segment gives
    /// kappa r + J r^2 / 2; never above K r (K r for a NaN kappa; docs/math.md, "LieFlow flow
    /// and window bounds").
    #[inline]
    fn slope_change(&self, kappa: f64, r: f64) -> f64 {
        ((kappa + 0.5 * self.twist_bound * r) * r).min(self.bend_bound * r)
    }
}

/// The local norms of each coupling layer at the conditioner input b_k of an inverse pass
/// (indexed by layer): ||T_k'(b_k)||_F and a bound kappa_k >= ||A_k(b_k)||_F (see
/// [`LieBijection::inverse_bounds_on_ball`]), and, for a pass along a path, [`PathNorms`].
#[derive(Clone, Copy, Debug)]
pub(super) struct LayerNorms {
    pub(super) slopes: [f64; MAX_LIE_LAYERS],
    pub(super) curvatures: [f64; MAX_LIE_LAYERS],
    pub(super) path: Option<PathNorms>,
}

/// What an inverse pass along a latent path direction v (the pass's first column) records
/// (docs/math.md, "Path bounds"): ||v_b|| and ||s_b|| at each layer's input (indexed by layer;
/// v the column pulled back so far, s = D^2 [v, v] of the layers so far), and at the end
/// ||S v|| (the speed ||f|| where v = -alpha u) and ||S s||.
#[derive(Clone, Copy, Debug)]
pub(super) struct PathNorms {
    pub(super) tangents: [f64; MAX_LIE_LAYERS],
    pub(super) seconds: [f64; MAX_LIE_LAYERS],
    pub(super) speed: f64,
    pub(super) second: f64,
}

/// [`LieBijection::inverse_bounds_from_local`]: L and M (the bounds of ||D psi^-1|| and of its
/// second derivative on the ball) and, with path norms, (rho_t, rho_s), the bounds of how far
/// the tangent S D Phi^-1 v and the second derivative S D^2 Phi^-1 [v, v] move from their
/// values at the centre on the latent segment.
#[derive(Clone, Copy, Debug)]
pub(super) struct BallBounds {
    pub(super) lipschitz: f64,
    pub(super) second: f64,
    pub(super) path: Option<(f64, f64)>,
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

/// The smaller of two upper bounds; NaN where `ball` (the bound that is always computed) is NaN,
/// so that a non-finite state never certifies; a NaN `path` bound is ignored.
#[inline]
fn tighter(ball: f64, path: f64) -> f64 {
    if path < ball {
        path
    } else {
        ball
    }
}

impl LieFlowDs {
    /// The window bounds from the latent start u0 = psi(y), with the local norms of the inverse
    /// pass from u0 (docs/math.md, "LieFlow flow and window bounds"): the ball bounds (L, M)
    /// and, where the pass carried the path ([`PathNorms`]), the tighter path bounds, which are
    /// exact at zero width ("Path bounds"). Each is an upper bound, so the smaller is kept.
    #[inline]
    fn window_of_latent(&self, u0: &Vector6<f64>, local: &LayerNorms, width: f64) -> FlowWindow {
        if width.is_nan() {
            // No window: nothing is certified over it.
            return FlowWindow {
                radius: f64::NAN,
                speed: f64::NAN,
                acceleration: f64::NAN,
            };
        }
        let alpha = self.rate;
        let n = u0.norm();
        // 1 - e^{-alpha w}, without cancellation for small widths: the latent segment
        // {lambda u0 : 1 - lambda <= 1 - e^{-alpha w}} lies in the ball of this radius around u0.
        let shrink = -(-alpha * width.max(0.0)).exp_m1();
        let reach = n * shrink;
        // The segment's length in seconds of decay, the integral of e^{-alpha s} over [0, w].
        let span = shrink / alpha;
        let bounds = self
            .bijection
            .inverse_bounds_from_local(u0, local, reach, span);
        let (l, m) = (bounds.lipschitz, bounds.second);
        let slack = 1.0 + ROUNDING;
        // Rounding is absolute as well as relative (the slack): the bounds allow a latent error
        // delta (`LieBijection::rounding`), which matters next to the attractor, where the
        // motion itself is tiny.
        let delta = self.bijection.rounding(n);
        let far = n + delta;
        let ball = FlowWindow {
            radius: l * (reach + delta) * slack,
            speed: alpha * l * far * slack,
            acceleration: alpha * alpha * far * (m * far + l) * slack,
        };
        let (Some(path), Some((rho_t, rho_s))) = (&local.path, bounds.path) else {
            return ball;
        };
        // With v = -alpha u0, w = lambda u0 and lambda = e^{-alpha s} <= 1:
        // x'(s) = lambda S D Phi^-1(w) v and
        // x''(s) = lambda^2 S D^2 Phi^-1(w)[v, v] - alpha lambda S D Phi^-1(w) v; the bounds
        // hold for every w on the segment. A latent error delta moves -alpha D psi^-1(u) u by
        // at most alpha (L + M n) delta and psi^-1(u) by L delta.
        let floor = alpha * (l + m * n) * delta;
        let speed = (path.speed + rho_t + floor) * slack;
        let acceleration = (path.second + rho_s + alpha * floor + alpha * speed) * slack;
        // ||x(s) - y|| <= the path's length, at most the integral of e^{-alpha s} times the
        // speed bound: speed (1 - e^{-alpha w}) / alpha (speed / alpha for the whole future).
        let radius = (speed * span + l * delta) * slack;
        FlowWindow {
            radius: tighter(ball.radius, radius),
            speed: tighter(ball.speed, speed),
            acceleration: tighter(ball.acceleration, acceleration),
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
        let (xt, _) = self
            .bijection
            .inverse_pass(&(y0 * decay), &mut columns, false);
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
        let (state, local) = self.bijection.inverse_pass(u, &mut columns, true);
        let mut data = [0.0; ROLLOUT_DATA];
        let (slopes, rest) = data.split_at_mut(LOCAL_LAYERS);
        let (curvatures, rest) = rest.split_at_mut(LOCAL_LAYERS);
        let (tangents, rest) = rest.split_at_mut(LOCAL_LAYERS);
        let (seconds, last) = rest.split_at_mut(LOCAL_LAYERS);
        let path = local.path.as_ref();
        for (k, (((s, c), t), d)) in slopes
            .iter_mut()
            .zip(curvatures.iter_mut())
            .zip(tangents.iter_mut())
            .zip(seconds.iter_mut())
            .enumerate()
        {
            *s = round_up_to_f32(local.slopes[k]);
            *c = round_up_to_f32(local.curvatures[k]);
            *t = round_up_to_f32(path.map_or(f64::NAN, |p| p.tangents[k]));
            *d = round_up_to_f32(path.map_or(f64::NAN, |p| p.seconds[k]));
        }
        last[0] = round_up_to_f32(path.map_or(f64::NAN, |p| p.second));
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
    /// bounds"); each the smaller of that and the path bound (the speed ||f(y)|| and the second
    /// derivative at y plus how far they can move along the segment, "Path bounds"), raised by
    /// a relative 1e-9 and an absolute floor for rounding. NaN at a non-finite y or width (so
    /// never read as certified).
    fn window(&self, y: &Vector6<f64>, width: f64) -> FlowWindow {
        let u0 = self.bijection.forward(y);
        let mut columns = [std::array::from_fn(|k| -self.rate * u0[k])];
        let (_, local) = self.bijection.inverse_pass(&u0, &mut columns, true);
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
        // K_k >= ||A_k(b)||_F, and no path bounds (the point keeps no path norms for them).
        let mut local = LayerNorms {
            slopes: [0.0; MAX_LIE_LAYERS],
            curvatures: [0.0; MAX_LIE_LAYERS],
            path: None,
        };
        let data = |block: usize, k: usize| f64::from(point.data[block * LOCAL_LAYERS + k]);
        for (k, layer) in self.bijection.layers.iter().enumerate() {
            if k < LOCAL_LAYERS {
                local.slopes[k] = data(0, k);
                local.curvatures[k] = data(1, k);
            } else {
                local.slopes[k] = layer.slope_bound;
                local.curvatures[k] = layer.bend_bound;
            }
        }
        let layers = self.bijection.layers.len();
        if layers <= LOCAL_LAYERS {
            let mut path = PathNorms {
                tangents: [0.0; MAX_LIE_LAYERS],
                seconds: [0.0; MAX_LIE_LAYERS],
                speed: point.velocity.norm(),
                second: data(4, 0),
            };
            for k in 0..layers {
                path.tangents[k] = data(2, k);
                path.seconds[k] = data(3, k);
            }
            local.path = Some(path);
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

    /// A point is an inverse pass (one sin_cos per feature per layer).
    fn costly_points(&self) -> bool {
        true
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

#[cfg(test)]
mod tests {
    use super::tighter;

    /// The smaller bound wins, but a NaN ball bound (a non-finite state) is never replaced by a
    /// finite path bound, and a NaN path bound never replaces the ball's.
    #[test]
    fn tighter_keeps_nan_ball_bounds() {
        assert_eq!(tighter(2.0, 1.0), 1.0);
        assert_eq!(tighter(1.0, 2.0), 1.0);
        assert!(tighter(f64::NAN, 1.0).is_nan());
        assert_eq!(tighter(1.0, f64::NAN), 1.0);
        assert_eq!(tighter(f64::INFINITY, 3.0), 3.0);
    }
}
