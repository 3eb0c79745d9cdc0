//! Stable dynamical systems x_dot = f(x) with an attractor x* and a checked stability certificate.
//!
//! The paper (Sec. "Background", Eq. stability) needs of a DS its velocity field, a single attractor
//! (Assumption 1) and an exponential-stability certificate V_L(x) = (x - x*)^T P (x - x*) with
//! V_L_dot <= -alpha_L V_L and c1 ||x - x*||^2 <= V_L <= c2 ||x - x*||^2, from which the truncation
//! horizon of Eq. (tfin) is computed (Assumption 2). Where the flow phi_tau(x) is known in closed
//! form (Sec. "Analytical DS"), [`Flow`] exposes it with its sensitivity d phi_tau / dx.
//!
//! Models: [`LinearDs`] x_dot = A (x - x*) for any Hurwitz A (also non-normal), [`SpiralDs`],
//! the LPV-DS [`LpvDs`] (Sec. "LPV-DS") and the stable Neural ODE [`StableNode`] with its ICNN
//! Lyapunov function (Sec. "Neural ODE", module [`neural`]) and the diffeomorphic latent-space DS
//! [`LatentDs`] (Sec. "Latent-Space DS", module [`latent`]); parameters serialise to JSON with
//! the `serde` feature.
//! A [`StabilityCertificate`] is never trusted: constructors either derive it (Lyapunov equation) or
//! verify the one given, and reject unstable or non-finite input with a typed [`Error`].
//!
//! Invariants: pure maths (no I/O, clock or threads); `velocity`, `jacobian`, `flow` and
//! `sensitivity` do not allocate; SI units, time in seconds.
//!
//! # Examples
//! ```
//! use ds_models::{DynamicalSystem, Flow, SpiralDs, SpiralSettings};
//! use nalgebra::Vector2;
//!
//! let ds = SpiralDs::new(SpiralSettings::default().with_decay_rate(0.5).with_angular_rate(2.0))?;
//! let x = Vector2::new(1.0, 0.0);
//! // The closed-form flow agrees with the velocity field at tau = 0.
//! let dt = 1e-6;
//! let fd = (ds.flow(&x, dt) - x) / dt;
//! assert!((fd - ds.velocity(&x)).norm() < 1e-5);
//! assert_eq!(ds.certificate().decay_rate(), 1.0); // alpha_L = 2 sigma with P = I
//! # Ok::<(), ds_models::Error>(())
//! ```

mod certificate;
mod error;
mod jacobian;
pub mod latent;
pub mod lieflow;
mod linear;
mod lpv;
pub mod neural;
mod spiral;

pub use certificate::{
    sample_grid, LyapunovFunction, StabilityCertificate, MAX_SAMPLE_STATES, SAMPLED_RATE_FRACTION,
};
pub use error::Error;
pub use jacobian::{finite_difference_jacobian, forward_jacobian, FINITE_DIFFERENCE_STEP};
pub use latent::{LatentDs, LatentDsParameters};
pub use lieflow::{LieFlowDs, LieFlowParameters};
pub use linear::{matrix_exponential, LinearDs};
pub use lpv::{LpvDs, LpvDsParameters};
pub use neural::{StableNode, StableNodeParameters};
pub use spiral::{SpiralDs, SpiralSettings};

use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// An autonomous, stable DS x_dot = f(x) (paper, Sec. "Dynamical Systems", Assumptions 1-2).
///
/// Non-finite values (docs/math.md, "Non-finite values"): f and J_f are NaN at a non-finite state
/// and where they cannot be computed (e.g. a Neural ODE beyond about 1e150, where its V_L
/// overflows); every consumer in the workspace turns that into a typed error.
pub trait DynamicalSystem<const N: usize>: Send + Sync {
    /// f(x), the commanded velocity (state units per second).
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N>;
    /// J_f(x) = d f / dx, used by the variational equation dS/dt = J_f S of rollout values.
    ///
    /// The default is a central finite difference of [`DynamicalSystem::velocity`]
    /// ([`finite_difference_jacobian`]: 2N evaluations of f, about 1e-10 relative error for a
    /// smooth f of unit scale; docs/math.md, "Jacobians of a new DS"), so a new DS needs only
    /// `velocity`, `attractor` and `certificate`. Override it with the analytic J_f, or with
    /// [`forward_jacobian`] for a field written over [`neural::Real`], where the rollout's
    /// sensitivity (and so grad V) must be exact.
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        finite_difference_jacobian(|y| self.velocity(y), x)
    }
    /// The attractor x*, the single equilibrium (Assumption 1).
    fn attractor(&self) -> &SVector<f64, N>;
    /// The exponential-stability certificate (Eq. stability), checked when the DS was built.
    fn certificate(&self) -> &StabilityCertificate<N>;
    /// f(x) and J_f(x) together (the right-hand side of the variational equation); override
    /// where the two share work.
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (self.velocity(x), self.jacobian(x))
    }
}

/// Bounds on a closed-form flow from a state over a time window [0, w] (see [`Flow::window`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowWindow {
    /// Upper bound of ||phi_s(y) - y|| for 0 <= s <= w (state length unit).
    pub radius: f64,
    /// Upper bound of ||d/ds phi_s(y)|| = ||f(phi_s(y))|| there (state units / s).
    pub speed: f64,
    /// Upper bound of ||d^2/ds^2 phi_s(y)|| = ||J_f f|| there (state units / s^2).
    pub acceleration: f64,
}

/// The entries of a flow's own data at a rollout point ([`RolloutPoint::data`]): four per LieFlow
/// coupling layer for the first eight (the depth of the trained LieFlow weights; deeper layers
/// use their global bounds) and one more. Few, so that a point copies in a few moves: the
/// minimum search keeps one per probe, also for flows that have no data.
pub const ROLLOUT_DATA: usize = 33;

/// What a flow computes once per rollout from its initial state x ([`Flow::rollout_origin`]),
/// so that every later point costs less: x itself by default; for the LieFlow DS the latent
/// point psi(x), whose flow is e^{-alpha tau} psi(x) (docs/math.md, "LieFlow flow and window bounds").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RolloutOrigin<const N: usize> {
    /// x, the initial state.
    pub state: SVector<f64, N>,
    /// The flow's own coordinates of x (psi(x) for the LieFlow DS; x by default).
    pub coordinates: SVector<f64, N>,
    /// d coordinates / dx (J_psi(x)) where [`Flow::rollout_origin`] was asked for it and the flow
    /// uses it for [`Flow::rollout_sensitivity`]; `None` by default.
    pub jacobian: Option<SMatrix<f64, N, N>>,
}

impl<const N: usize> RolloutOrigin<N> {
    /// The default origin: x, with no coordinates of its own.
    pub fn plain(x: &SVector<f64, N>) -> Self {
        Self {
            state: *x,
            coordinates: *x,
            jacobian: None,
        }
    }
}

/// One point of a rollout, phi_tau(x), with the velocity there and the flow's own data for its
/// window bound ([`Flow::rollout_point`], [`Flow::rollout_window`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RolloutPoint<const N: usize> {
    /// tau (s).
    pub time: f64,
    /// phi_tau(x).
    pub state: SVector<f64, N>,
    /// f(phi_tau(x)), the path's derivative d/dtau phi_tau(x).
    pub velocity: SVector<f64, N>,
    /// Flow-specific numbers computed with the state, in single precision so that a point stays
    /// small to copy (each flow rounds them the way its bounds need: the LieFlow DS keeps
    /// ||T_k'(b_k)||_F and the curvature norm ||A_k(b_k)||_F of its first eight coupling layers
    /// at this point and the norms of the path's tangent and second derivative there, rounded
    /// up); zero by default.
    pub data: [f32; ROLLOUT_DATA],
}

/// A DS whose flow phi_tau(x) is known in closed form (paper, Sec. "Analytical DS").
pub trait Flow<const N: usize>: DynamicalSystem<N> {
    /// phi_tau(x): the state reached from x after `tau` seconds (tau >= 0).
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N>;
    /// S(tau) = d phi_tau(x) / dx, the sensitivity of the flow to its initial state.
    fn sensitivity(&self, x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N>;
    /// phi_tau(x) and S(tau) together; linear flows override it to build e^{A tau} once.
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (self.flow(x, tau), self.sensitivity(x, tau))
    }
    /// Bounds on the motion of the flow from `y` over the window 0 <= s <= `width`, which the
    /// minimum search of a closed-form value function uses to prove that no minimum of h along
    /// the rollout lies between two of its samples (docs/math.md, "Minimum search"). The bounds
    /// must hold; loose is sound, tight is fast.
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow;
    /// A time (s) over which the flow turns and stretches by a bounded factor, 1 / ||J_f|| for a
    /// linear DS; the minimum search starts from intervals no longer than this.
    fn time_scale(&self) -> f64;
    /// Calls `visit(k, phi_{k step}(x))` for k = 0..count, in order, until it breaks. The
    /// default calls [`Flow::flow`] per sample; linear flows override it with a one-matrix
    /// recurrence.
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        for k in 0..count {
            if visit(k, &self.flow(x, k as f64 * step)).is_break() {
                return;
            }
        }
    }
    /// The rollout's origin ([`RolloutOrigin`]), with d coordinates / dx when `jacobian` is set
    /// and the flow has coordinates of its own. The default is [`RolloutOrigin::plain`].
    fn rollout_origin(&self, x: &SVector<f64, N>, jacobian: bool) -> RolloutOrigin<N> {
        let _ = jacobian;
        RolloutOrigin::plain(x)
    }
    /// The rollout point at time `tau` of the rollout from `origin`, given an earlier point
    /// `from` of the same rollout (flows may compute from either). The default is
    /// [`Flow::flow`] from `from` over tau - from.time (the origin itself at tau = from.time) and
    /// [`DynamicalSystem::velocity`] there, with zero data.
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<N>,
        from: &RolloutPoint<N>,
        tau: f64,
    ) -> RolloutPoint<N> {
        let _ = origin;
        let state = if tau == from.time {
            from.state
        } else {
            self.flow(&from.state, tau - from.time)
        };
        RolloutPoint {
            time: tau,
            state,
            velocity: self.velocity(&state),
            data: [0.0; ROLLOUT_DATA],
        }
    }
    /// The window bounds ([`Flow::window`]) from a rollout point over [0, `width`]; they must
    /// hold as [`Flow::window`]'s do. The default is [`Flow::window`] at the point's state.
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
        width: f64,
    ) -> FlowWindow {
        let _ = origin;
        self.window(&point.state, width)
    }
    /// S(tau) = d phi_tau(x) / dx at a rollout point (x the origin's state). The default is
    /// [`Flow::sensitivity`].
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
    ) -> SMatrix<f64, N, N> {
        self.sensitivity(&origin.state, point.time)
    }
    /// Calls `visit(k, point at k step)` for k = 0..count, in order, until it breaks. The default
    /// is [`Flow::sample_flow`] with [`DynamicalSystem::velocity`] at each state (zero data).
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<N>) -> ControlFlow<()>,
    ) {
        self.sample_flow(&origin.state, step, count, &mut |k, y| {
            visit(
                k,
                &RolloutPoint {
                    time: k as f64 * step,
                    state: *y,
                    velocity: self.velocity(y),
                    data: [0.0; ROLLOUT_DATA],
                },
            )
        })
    }
    /// V_L at the rollout point of time `tau` whose state is `state` (the certificate's
    /// Lyapunov function, as [`StabilityCertificate::lyapunov`] gives it there). The default
    /// evaluates it at the state; the LieFlow DS reads it off the latent point,
    /// ||e^{-alpha tau} psi(x)||^2.
    fn rollout_lyapunov(
        &self,
        origin: &RolloutOrigin<N>,
        tau: f64,
        state: &SVector<f64, N>,
    ) -> f64 {
        let _ = (origin, tau);
        self.certificate().lyapunov(state)
    }
    /// The radius of a ball around the point's state that holds the whole rest of the rollout
    /// from it (every s >= 0), or +infinity where the flow has no such bound (the default).
    fn rollout_future_radius(&self, origin: &RolloutOrigin<N>, point: &RolloutPoint<N>) -> f64 {
        let _ = (origin, point);
        f64::INFINITY
    }
    /// Whether a rollout point costs far more than keeping a copy of it (a pass through a
    /// network, as for the LieFlow DS): a minimum search then keeps the points of its first
    /// pass over the grid for the second instead of computing them again. False by default (a
    /// closed-form rotation is cheaper than the copy).
    fn costly_points(&self) -> bool {
        false
    }
}

impl<const N: usize, T: DynamicalSystem<N> + ?Sized> DynamicalSystem<N> for &T {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        (**self).velocity(x)
    }
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).jacobian(x)
    }
    fn attractor(&self) -> &SVector<f64, N> {
        (**self).attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        (**self).certificate()
    }
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).velocity_and_jacobian(x)
    }
}

impl<const N: usize, T: DynamicalSystem<N> + ?Sized> DynamicalSystem<N> for Box<T> {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        (**self).velocity(x)
    }
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).jacobian(x)
    }
    fn attractor(&self) -> &SVector<f64, N> {
        (**self).attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        (**self).certificate()
    }
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).velocity_and_jacobian(x)
    }
}

impl<const N: usize, T: DynamicalSystem<N> + ?Sized> DynamicalSystem<N> for std::sync::Arc<T> {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        (**self).velocity(x)
    }
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).jacobian(x)
    }
    fn attractor(&self) -> &SVector<f64, N> {
        (**self).attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        (**self).certificate()
    }
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).velocity_and_jacobian(x)
    }
}

impl<const N: usize, T: Flow<N> + ?Sized> Flow<N> for &T {
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
        (**self).flow(x, tau)
    }
    fn sensitivity(&self, x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N> {
        (**self).sensitivity(x, tau)
    }
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).flow_and_sensitivity(x, tau)
    }
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow {
        (**self).window(y, width)
    }
    fn time_scale(&self) -> f64 {
        (**self).time_scale()
    }
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        (**self).sample_flow(x, step, count, visit)
    }
    fn rollout_origin(&self, x: &SVector<f64, N>, jacobian: bool) -> RolloutOrigin<N> {
        (**self).rollout_origin(x, jacobian)
    }
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<N>,
        from: &RolloutPoint<N>,
        tau: f64,
    ) -> RolloutPoint<N> {
        (**self).rollout_point(origin, from, tau)
    }
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
        width: f64,
    ) -> FlowWindow {
        (**self).rollout_window(origin, point, width)
    }
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
    ) -> SMatrix<f64, N, N> {
        (**self).rollout_sensitivity(origin, point)
    }
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<N>) -> ControlFlow<()>,
    ) {
        (**self).sample_rollout(origin, step, count, visit)
    }
    fn rollout_lyapunov(
        &self,
        origin: &RolloutOrigin<N>,
        tau: f64,
        state: &SVector<f64, N>,
    ) -> f64 {
        (**self).rollout_lyapunov(origin, tau, state)
    }
    fn rollout_future_radius(&self, origin: &RolloutOrigin<N>, point: &RolloutPoint<N>) -> f64 {
        (**self).rollout_future_radius(origin, point)
    }
    fn costly_points(&self) -> bool {
        (**self).costly_points()
    }
}

impl<const N: usize, T: Flow<N> + ?Sized> Flow<N> for Box<T> {
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
        (**self).flow(x, tau)
    }
    fn sensitivity(&self, x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N> {
        (**self).sensitivity(x, tau)
    }
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).flow_and_sensitivity(x, tau)
    }
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow {
        (**self).window(y, width)
    }
    fn time_scale(&self) -> f64 {
        (**self).time_scale()
    }
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        (**self).sample_flow(x, step, count, visit)
    }
    fn rollout_origin(&self, x: &SVector<f64, N>, jacobian: bool) -> RolloutOrigin<N> {
        (**self).rollout_origin(x, jacobian)
    }
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<N>,
        from: &RolloutPoint<N>,
        tau: f64,
    ) -> RolloutPoint<N> {
        (**self).rollout_point(origin, from, tau)
    }
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
        width: f64,
    ) -> FlowWindow {
        (**self).rollout_window(origin, point, width)
    }
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
    ) -> SMatrix<f64, N, N> {
        (**self).rollout_sensitivity(origin, point)
    }
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<N>) -> ControlFlow<()>,
    ) {
        (**self).sample_rollout(origin, step, count, visit)
    }
    fn rollout_lyapunov(
        &self,
        origin: &RolloutOrigin<N>,
        tau: f64,
        state: &SVector<f64, N>,
    ) -> f64 {
        (**self).rollout_lyapunov(origin, tau, state)
    }
    fn rollout_future_radius(&self, origin: &RolloutOrigin<N>, point: &RolloutPoint<N>) -> f64 {
        (**self).rollout_future_radius(origin, point)
    }
    fn costly_points(&self) -> bool {
        (**self).costly_points()
    }
}

impl<const N: usize, T: Flow<N> + ?Sized> Flow<N> for std::sync::Arc<T> {
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
        (**self).flow(x, tau)
    }
    fn sensitivity(&self, x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N> {
        (**self).sensitivity(x, tau)
    }
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).flow_and_sensitivity(x, tau)
    }
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow {
        (**self).window(y, width)
    }
    fn time_scale(&self) -> f64 {
        (**self).time_scale()
    }
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        (**self).sample_flow(x, step, count, visit)
    }
    fn rollout_origin(&self, x: &SVector<f64, N>, jacobian: bool) -> RolloutOrigin<N> {
        (**self).rollout_origin(x, jacobian)
    }
    fn rollout_point(
        &self,
        origin: &RolloutOrigin<N>,
        from: &RolloutPoint<N>,
        tau: f64,
    ) -> RolloutPoint<N> {
        (**self).rollout_point(origin, from, tau)
    }
    fn rollout_window(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
        width: f64,
    ) -> FlowWindow {
        (**self).rollout_window(origin, point, width)
    }
    fn rollout_sensitivity(
        &self,
        origin: &RolloutOrigin<N>,
        point: &RolloutPoint<N>,
    ) -> SMatrix<f64, N, N> {
        (**self).rollout_sensitivity(origin, point)
    }
    fn sample_rollout(
        &self,
        origin: &RolloutOrigin<N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &RolloutPoint<N>) -> ControlFlow<()>,
    ) {
        (**self).sample_rollout(origin, step, count, visit)
    }
    fn rollout_lyapunov(
        &self,
        origin: &RolloutOrigin<N>,
        tau: f64,
        state: &SVector<f64, N>,
    ) -> f64 {
        (**self).rollout_lyapunov(origin, tau, state)
    }
    fn rollout_future_radius(&self, origin: &RolloutOrigin<N>, point: &RolloutPoint<N>) -> f64 {
        (**self).rollout_future_radius(origin, point)
    }
    fn costly_points(&self) -> bool {
        (**self).costly_points()
    }
}

/// Whether every entry of a fixed-size vector or matrix is finite. Cheap enough for every tick:
/// it runs over the contiguous slice (nalgebra's strided matrix iterator is several times slower
/// on this path).
#[inline]
pub fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.as_slice().iter().all(|v| v.is_finite())
}

/// An upper bound of e^x for x >= 0, cheap where the window bounds need it most (small x):
/// e^x <= 1 + x + x^2 for 0 <= x <= 3/2 (e^x - 1 - x = x^2 (1/2 + x/6 + ...) <= x^2 there), e^x
/// itself beyond.
#[inline]
pub(crate) fn exp_upper_bound(x: f64) -> f64 {
    if x <= 1.5 {
        1.0 + x + x * x
    } else {
        x.exp()
    }
}

/// Each named value must be finite ([`Error::NotFinite`]) and > 0 ([`Error::NotPositive`]).
pub(crate) fn check_positive(values: &[(&'static str, f64)]) -> Result<(), Error> {
    for &(what, value) in values {
        if !value.is_finite() {
            return Err(Error::NotFinite { what });
        }
        if value <= 0.0 {
            return Err(Error::NotPositive { what, value });
        }
    }
    Ok(())
}

pub(crate) fn check_finite_matrix<const R: usize, const C: usize>(
    what: &'static str,
    m: &SMatrix<f64, R, C>,
) -> Result<(), Error> {
    if all_finite(m) {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}
