//! The diffeomorphic latent-space DS (paper, Sec. "Latent-Space DS"; Rana et al., "Euclideanizing
//! flows"): a learned bijection psi: R^2 -> R^2 onto a latent space where the dynamics are a
//! straight decay to the origin, y_dot = -y / ||y|| (the paper's unit-speed radial decay) or
//! y_dot = -k y, so that x_dot = J_psi(x)^-1 y_dot(psi(x)).
//!
//! psi is a chain of additive coupling layers with random-Fourier conditioners (docs/math.md,
//! "Latent-space DS"): each layer rotates the normalised state by a fixed angle, then shifts one
//! coordinate by t(a) = c a + sum_j w_j cos(omega_j a + beta_j) of the other coordinate a. Each
//! layer has unit Jacobian determinant, an exact inverse (subtract the same shift) and an
//! analytic Jacobian [[1, 0], [t'(a), 1]]; |t'| <= |c| + sum |w_j omega_j| and |t''| <= sum |w_j|
//! omega_j^2, which give the proven Lipschitz bounds the sound latent obstacle image needs
//! ([`Bijection::jacobian_bound_on_ball`]) and the global bound of psi^-1 the certificate needs
//! ([`Bijection::inverse_lipschitz`]). A final positive diagonal scaling D sets the latent units
//! (for the unit-speed decay, a latent length is a time in seconds).
//!
//! Passes are generic over the scalar ([`Real`]) so that the Jacobian of the velocity field, which
//! contains J_psi, comes from one forward-mode [`Dual`] pass. Nothing here allocates after
//! construction.

use crate::neural::{Dual, Real};
use crate::{DynamicalSystem, Error, LyapunovFunction, StabilityCertificate};
use nalgebra::{Matrix2, Vector2};
use std::sync::Arc;

/// The most coupling layers a bijection may have.
pub const MAX_COUPLING_LAYERS: usize = 32;
/// The most random-Fourier features a conditioner may have.
pub const MAX_FEATURES: usize = 64;

/// One additive coupling layer: z <- R(rotation) z, then `z[updates] += t(z[1 - updates])` with
/// t(a) = slope a + sum_j weights_j cos(frequencies_j a + phases_j) (normalised units).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CouplingParameters {
    /// The angle (rad) of the fixed rotation applied before the coupling.
    pub rotation: f64,
    /// The coordinate the layer shifts: 0 or 1 (the other one conditions the shift).
    pub updates: usize,
    /// omega_j, the random-Fourier frequencies (1 / normalised length).
    pub frequencies: Vec<f64>,
    /// beta_j, the random phases (rad).
    pub phases: Vec<f64>,
    /// w_j, the trained feature weights (normalised length).
    pub weights: Vec<f64>,
    /// c, the trained linear shear (dimensionless).
    pub slope: f64,
}

/// The weights of psi (the JSON export of the trainer, `ds_learn::fit_latent_ds`).
/// psi(x) = D (Phi((x - x*) / scale) - Phi(0)), Phi the coupling chain, D = diag(latent_scales).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BijectionParameters {
    /// x*, mapped to the latent origin (m).
    pub attractor: Vec<f64>,
    /// The normalising length (m, > 0).
    pub scale: f64,
    /// The coupling layers, applied in order.
    pub layers: Vec<CouplingParameters>,
    /// D's two entries (latent unit per normalised length, > 0).
    pub latent_scales: Vec<f64>,
}

/// The latent dynamics (paper, Sec. "Latent-Space DS").
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum LatentDynamics {
    /// y_dot = -y / max(||y||, core_radius) (0 at y = 0). With `core_radius` 0 this is the
    /// paper's unit-speed decay, phi_tau(y0) = y0 max(1 - tau / ||y0||, 0), exact horizon
    /// T = ||y0|| (latent lengths are seconds); it is discontinuous at the origin, so fixed-step
    /// integrators chatter there. A core radius c > 0 (latent seconds, finite) keeps unit speed
    /// down to ||y|| = c and decays exponentially at rate 1/c inside: the same straight path, so
    /// the same value function (docs/math.md, "Latent-space DS").
    UnitSpeed {
        /// c (latent units, finite, >= 0).
        core_radius: f64,
    },
    /// y_dot = -rate y (rate in 1/s): phi_tau(y0) = y0 e^{-rate tau}.
    Exponential {
        /// k (1/s, > 0).
        rate: f64,
    },
}

/// A latent DS as saved: the bijection and the latent dynamics.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LatentDsParameters {
    /// psi.
    pub bijection: BijectionParameters,
    /// The latent flow.
    pub dynamics: LatentDynamics,
}

#[derive(Clone, Debug)]
struct Coupling {
    cos: f64,
    sin: f64,
    updates: usize,
    frequencies: Vec<f64>,
    phases: Vec<f64>,
    weights: Vec<f64>,
    slope: f64,
    /// |c| + sum |w_j omega_j| >= |t'| everywhere.
    slope_bound: f64,
    /// sum |w_j| omega_j^2 >= |t''| everywhere.
    curvature_bound: f64,
}

impl Coupling {
    /// t(a) and t'(a).
    #[inline]
    fn shift<T: Real>(&self, a: T) -> (T, T) {
        let mut t = a * self.slope;
        let mut dt = T::constant(self.slope);
        for ((&w, &om), &be) in self.weights.iter().zip(&self.frequencies).zip(&self.phases) {
            let arg = a * om + be;
            let (s, c) = arg.value().sin_cos();
            t = t + arg.chain(c, -s) * w;
            dt = dt + arg.chain(s, c) * (-w * om);
        }
        (t, dt)
    }
}

/// The spectral norm bound of [[1, 0], [g, 1]] (and of its inverse) for |g| <= g_max:
/// (g + sqrt(g^2 + 4)) / 2, its exact largest singular value at |g| = g_max.
#[inline]
fn shear_norm(g_max: f64) -> f64 {
    0.5 * (g_max + (g_max * g_max + 4.0).sqrt())
}

/// The bijection psi: R^2 -> R^2 with psi(x*) = 0 (module docs).
#[derive(Clone, Debug)]
pub struct Bijection {
    parameters: BijectionParameters,
    attractor: Vector2<f64>,
    scale: f64,
    layers: Vec<Coupling>,
    latent_scales: Vector2<f64>,
    /// Phi(0), subtracted so that psi(x*) = 0.
    offset: Vector2<f64>,
}

fn finite(what: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}

impl Bijection {
    /// Validates the weights (finite, positive scales, matching feature lists, at most
    /// [`MAX_COUPLING_LAYERS`] layers of at most [`MAX_FEATURES`] features, `updates` 0 or 1).
    pub fn new(parameters: BijectionParameters) -> Result<Self, Error> {
        let p = &parameters;
        for (what, v) in [
            ("attractor", &p.attractor),
            ("latent scales", &p.latent_scales),
        ] {
            if v.len() != 2 {
                return Err(Error::LengthMismatch {
                    what,
                    expected: 2,
                    found: v.len(),
                });
            }
        }
        for &a in &p.attractor {
            finite("attractor", a)?;
        }
        crate::check_positive(&[
            ("bijection scale", p.scale),
            ("latent scale D_0", p.latent_scales[0]),
            ("latent scale D_1", p.latent_scales[1]),
        ])?;
        if p.layers.len() > MAX_COUPLING_LAYERS {
            return Err(Error::NetworkShape {
                what: "bijection",
                detail: format!(
                    "{} coupling layers, at most {MAX_COUPLING_LAYERS}",
                    p.layers.len()
                ),
            });
        }
        let mut layers = Vec::with_capacity(p.layers.len());
        for (k, l) in p.layers.iter().enumerate() {
            let n = l.frequencies.len();
            if l.phases.len() != n || l.weights.len() != n {
                return Err(Error::NetworkShape {
                    what: "bijection",
                    detail: format!(
                        "layer {k}: {n} frequencies, {} phases, {} weights (must match)",
                        l.phases.len(),
                        l.weights.len()
                    ),
                });
            }
            if n > MAX_FEATURES {
                return Err(Error::NetworkShape {
                    what: "bijection",
                    detail: format!("layer {k}: {n} features, at most {MAX_FEATURES}"),
                });
            }
            if l.updates > 1 {
                return Err(Error::NetworkShape {
                    what: "bijection",
                    detail: format!("layer {k} updates coordinate {}, must be 0 or 1", l.updates),
                });
            }
            finite("coupling rotation", l.rotation)?;
            finite("coupling slope", l.slope)?;
            for ((&w, &om), &be) in l.weights.iter().zip(&l.frequencies).zip(&l.phases) {
                finite("coupling weight", w)?;
                finite("coupling frequency", om)?;
                finite("coupling phase", be)?;
            }
            let slope_bound = l.slope.abs()
                + l.weights
                    .iter()
                    .zip(&l.frequencies)
                    .map(|(w, om)| (w * om).abs())
                    .sum::<f64>();
            let curvature_bound = l
                .weights
                .iter()
                .zip(&l.frequencies)
                .map(|(w, om)| w.abs() * om * om)
                .sum::<f64>();
            finite("coupling slope bound", slope_bound)?;
            finite("coupling curvature bound", curvature_bound)?;
            let (sin, cos) = l.rotation.sin_cos();
            layers.push(Coupling {
                cos,
                sin,
                updates: l.updates,
                frequencies: l.frequencies.clone(),
                phases: l.phases.clone(),
                weights: l.weights.clone(),
                slope: l.slope,
                slope_bound,
                curvature_bound,
            });
        }
        let mut out = Self {
            attractor: Vector2::new(p.attractor[0], p.attractor[1]),
            scale: p.scale,
            layers,
            latent_scales: Vector2::new(p.latent_scales[0], p.latent_scales[1]),
            offset: Vector2::zeros(),
            parameters,
        };
        let (phi0, _) = out.chain([0.0, 0.0]);
        out.offset = Vector2::new(phi0[0], phi0[1]);
        finite("Phi(0)", out.offset.x)?;
        finite("Phi(0)", out.offset.y)?;
        if !(out.inverse_lipschitz().is_finite() && out.lipschitz().is_finite()) {
            return Err(Error::NotFinite {
                what: "Lipschitz bound of the bijection",
            });
        }
        Ok(out)
    }

    /// The weights it was built from.
    pub fn parameters(&self) -> &BijectionParameters {
        &self.parameters
    }

    /// x*, with psi(x*) = 0.
    pub fn attractor(&self) -> &Vector2<f64> {
        &self.attractor
    }

    /// Phi(z) and dPhi/dz for a normalised z (no offset, no D).
    #[inline]
    fn chain<T: Real>(&self, z: [T; 2]) -> ([T; 2], [[T; 2]; 2]) {
        let (zero, one) = (T::constant(0.0), T::constant(1.0));
        let mut z = z;
        let mut j = [[one, zero], [zero, one]];
        for l in &self.layers {
            z = [z[0] * l.cos - z[1] * l.sin, z[0] * l.sin + z[1] * l.cos];
            for k in 0..2 {
                let (a, b) = (j[0][k], j[1][k]);
                j[0][k] = a * l.cos - b * l.sin;
                j[1][k] = a * l.sin + b * l.cos;
            }
            let (u, o) = (l.updates, 1 - l.updates);
            let (t, dt) = l.shift(z[o]);
            z[u] = z[u] + t;
            for k in 0..2 {
                j[u][k] = j[u][k] + dt * j[o][k];
            }
        }
        (z, j)
    }

    /// psi(x) and J_psi(x) = d psi / dx, generic over the scalar.
    #[inline]
    pub fn forward_real<T: Real>(&self, x: [T; 2]) -> ([T; 2], [[T; 2]; 2]) {
        let inv = 1.0 / self.scale;
        let z = [
            (x[0] + (-self.attractor.x)) * inv,
            (x[1] + (-self.attractor.y)) * inv,
        ];
        let (phi, j) = self.chain(z);
        let d = [self.latent_scales.x, self.latent_scales.y];
        let off = [self.offset.x, self.offset.y];
        let y = [(phi[0] + (-off[0])) * d[0], (phi[1] + (-off[1])) * d[1]];
        let jac = [
            [j[0][0] * (d[0] * inv), j[0][1] * (d[0] * inv)],
            [j[1][0] * (d[1] * inv), j[1][1] * (d[1] * inv)],
        ];
        (y, jac)
    }

    /// psi(x) (latent coordinates). NaN at a non-finite x.
    #[inline]
    pub fn forward(&self, x: &Vector2<f64>) -> Vector2<f64> {
        self.forward_with_jacobian(x).0
    }

    /// psi(x) and J_psi(x).
    #[inline]
    pub fn forward_with_jacobian(&self, x: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (y, j) = self.forward_real([x.x, x.y]);
        (
            Vector2::new(y[0], y[1]),
            Matrix2::new(j[0][0], j[0][1], j[1][0], j[1][1]),
        )
    }

    /// psi^-1(y), exact: each layer's shift is subtracted and its rotation undone, in reverse.
    pub fn inverse(&self, y: &Vector2<f64>) -> Vector2<f64> {
        let mut z = [
            y.x / self.latent_scales.x + self.offset.x,
            y.y / self.latent_scales.y + self.offset.y,
        ];
        for l in self.layers.iter().rev() {
            let (u, o) = (l.updates, 1 - l.updates);
            let (t, _) = l.shift(z[o]);
            z[u] -= t;
            z = [z[0] * l.cos + z[1] * l.sin, -z[0] * l.sin + z[1] * l.cos];
        }
        self.attractor + self.scale * Vector2::new(z[0], z[1])
    }

    /// An upper bound of ||J_psi||_2 over the ball ||x - centre|| <= radius (docs/math.md,
    /// "Latent obstacle image"): the ball is pushed through the layers as a ball, each coupling's
    /// slope over it bounded by |t'(a)| + |t''|_max rho (at most the global |t'|_max), each layer's
    /// norm by (g + sqrt(g^2 + 4)) / 2; the product of the layer bounds times max D / scale.
    /// Rounded up by a relative 1e-12. NaN for non-finite input.
    pub fn jacobian_bound_on_ball(&self, centre: &Vector2<f64>, radius: f64) -> f64 {
        if !(centre.iter().all(|v| v.is_finite()) && radius.is_finite() && radius >= 0.0) {
            return f64::NAN;
        }
        let mut z = [
            (centre.x - self.attractor.x) / self.scale,
            (centre.y - self.attractor.y) / self.scale,
        ];
        let mut rho = radius / self.scale;
        let mut bound = 1.0 / self.scale;
        for l in &self.layers {
            z = [z[0] * l.cos - z[1] * l.sin, z[0] * l.sin + z[1] * l.cos];
            let (u, o) = (l.updates, 1 - l.updates);
            let (t, dt) = l.shift(z[o]);
            let g = (dt.abs() + l.curvature_bound * rho).min(l.slope_bound);
            let lambda = shear_norm(g);
            z[u] += t;
            rho *= lambda;
            bound *= lambda;
        }
        bound * self.latent_scales.max() * (1.0 + 1e-12)
    }

    /// A global Lipschitz bound of psi: max D / scale times the product over layers of
    /// (G + sqrt(G^2 + 4)) / 2, G = |c| + sum |w_j omega_j|.
    pub fn lipschitz(&self) -> f64 {
        let p: f64 = self
            .layers
            .iter()
            .map(|l| shear_norm(l.slope_bound))
            .product();
        p * self.latent_scales.max() / self.scale * (1.0 + 1e-12)
    }

    /// A global Lipschitz bound L_inv of psi^-1 (so ||psi(x)|| >= ||x - x*|| / L_inv): scale /
    /// min D times the same product (a shear and its inverse have the same norm).
    pub fn inverse_lipschitz(&self) -> f64 {
        let p: f64 = self
            .layers
            .iter()
            .map(|l| shear_norm(l.slope_bound))
            .product();
        p * self.scale / self.latent_scales.min() * (1.0 + 1e-12)
    }
}

impl LatentDynamics {
    /// y_dot at y.
    #[inline]
    fn velocity<T: Real>(self, y: [T; 2]) -> [T; 2] {
        match self {
            Self::UnitSpeed { core_radius } => {
                let r2 = y[0] * y[0] + y[1] * y[1];
                if r2.value() == 0.0 {
                    return [T::constant(0.0), T::constant(0.0)];
                }
                let r = r2.value().sqrt();
                if r <= core_radius {
                    return [y[0] * (-1.0 / core_radius), y[1] * (-1.0 / core_radius)];
                }
                let r = r2.chain(r, 0.5 / r);
                [-(y[0] / r), -(y[1] / r)]
            }
            Self::Exponential { rate } => [y[0] * (-rate), y[1] * (-rate)],
        }
    }
}

/// V_L of the latent DS: e^{||psi(x)||} - 1 for the unit-speed decay (V_L_dot = -e^{||y||} <=
/// -V_L: alpha_L = 1/s; inside a core of radius c, V_L_dot = -e^r r / c <= -(e^r - 1) / c:
/// alpha_L = min(1, 1/c)), ||psi(x)||^2 for y_dot = -k y (alpha_L = 2k). Its sublevel sets are
/// psi^-1 of discs: connected and containing x* but not star-shaped in general; connectedness is
/// what the terminal level needs (a connected sublevel set below the minimum on the eta-sphere
/// cannot cross it; docs/math.md, "Latent-space DS").
#[derive(Clone, Debug)]
pub struct LatentLyapunov {
    bijection: Bijection,
    dynamics: LatentDynamics,
}

impl LatentLyapunov {
    fn of_radius(&self, r: f64) -> f64 {
        match self.dynamics {
            LatentDynamics::UnitSpeed { .. } => r.exp_m1(),
            LatentDynamics::Exponential { .. } => r * r,
        }
    }
}

impl LyapunovFunction<2> for LatentLyapunov {
    fn value_and_gradient(&self, x: &Vector2<f64>) -> (f64, Vector2<f64>) {
        let (y, j) = self.bijection.forward_with_jacobian(x);
        let r = y.norm();
        match self.dynamics {
            LatentDynamics::UnitSpeed { .. } => {
                let g = if r > 0.0 {
                    j.transpose() * (y * (r.exp() / r))
                } else {
                    Vector2::zeros()
                };
                (r.exp_m1(), g)
            }
            LatentDynamics::Exponential { .. } => (r * r, 2.0 * j.transpose() * y),
        }
    }

    /// g(radius / L_inv), g(r) = e^r - 1 or r^2: ||psi(x)|| >= ||x - x*|| / L_inv.
    fn sphere_minimum(&self, radius: f64) -> f64 {
        self.of_radius(radius / self.bijection.inverse_lipschitz())
    }
}

/// The latent-space DS x_dot = J_psi(x)^-1 y_dot(psi(x)) (paper, Sec. "Latent-Space DS"), stable
/// by construction: its certificate is [`LatentLyapunov`] with c1 = 1 / (2 L_inv^2) (unit speed:
/// e^r - 1 >= r^2 / 2) or 1 / L_inv^2 (exponential).
///
/// # Examples
/// ```
/// use ds_models::latent::{BijectionParameters, CouplingParameters, LatentDs, LatentDsParameters, LatentDynamics};
/// use ds_models::DynamicalSystem;
/// use nalgebra::Vector2;
///
/// let layer = CouplingParameters { rotation: 0.3, updates: 1, frequencies: vec![2.0], phases: vec![0.5], weights: vec![0.2], slope: 0.1 };
/// let ds = LatentDs::new(LatentDsParameters {
///     bijection: BijectionParameters { attractor: vec![0.0, 0.0], scale: 1.0, layers: vec![layer], latent_scales: vec![2.0, 1.0] },
///     dynamics: LatentDynamics::UnitSpeed { core_radius: 0.0 },
/// })?;
/// let x = Vector2::new(0.4, -0.2);
/// let psi = ds.bijection();
/// // Round trip, and the latent velocity of f(x) is the unit-speed decay.
/// assert!((psi.inverse(&psi.forward(&x)) - x).norm() < 1e-14);
/// let (y, j) = psi.forward_with_jacobian(&x);
/// assert!((j * ds.velocity(&x) + y / y.norm()).norm() < 1e-12);
/// # Ok::<(), ds_models::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct LatentDs {
    parameters: LatentDsParameters,
    bijection: Bijection,
    dynamics: LatentDynamics,
    certificate: StabilityCertificate<2>,
}

impl LatentDs {
    /// Builds psi and the certificate; rejects bad weights ([`Bijection::new`]) and a
    /// non-positive or non-finite exponential rate.
    pub fn new(parameters: LatentDsParameters) -> Result<Self, Error> {
        let bijection = Bijection::new(parameters.bijection.clone())?;
        let dynamics = parameters.dynamics;
        let l_inv = bijection.inverse_lipschitz();
        let (rate, c1) = match dynamics {
            LatentDynamics::UnitSpeed { core_radius } => {
                finite("latent core radius", core_radius)?;
                if core_radius < 0.0 {
                    return Err(Error::NotPositive {
                        what: "latent core radius (0 allowed)",
                        value: core_radius,
                    });
                }
                let rate = if core_radius > 1.0 {
                    1.0 / core_radius
                } else {
                    1.0
                };
                (rate, 0.5 / (l_inv * l_inv))
            }
            LatentDynamics::Exponential { rate } => {
                crate::check_positive(&[("latent decay rate", rate)])?;
                (2.0 * rate, 1.0 / (l_inv * l_inv))
            }
        };
        let lyapunov = LatentLyapunov {
            bijection: bijection.clone(),
            dynamics,
        };
        let certificate =
            StabilityCertificate::learned(*bijection.attractor(), Arc::new(lyapunov), rate, c1)?;
        Ok(Self {
            parameters,
            bijection,
            dynamics,
            certificate,
        })
    }

    /// The weights.
    pub fn parameters(&self) -> &LatentDsParameters {
        &self.parameters
    }

    /// psi.
    pub fn bijection(&self) -> &Bijection {
        &self.bijection
    }

    /// The latent flow.
    pub fn dynamics(&self) -> LatentDynamics {
        self.dynamics
    }

    /// The latent rollout phi_tau(y0) (exact; paper, Sec. "Latent-Space DS").
    pub fn latent_flow(&self, y0: &Vector2<f64>, tau: f64) -> Vector2<f64> {
        match self.dynamics {
            LatentDynamics::UnitSpeed { core_radius } => {
                let r = y0.norm();
                if r == 0.0 {
                    return *y0;
                }
                // Unit speed down to the core, then e^{-s / c} inside it.
                let (r_core, s) = if r > core_radius {
                    let t_core = r - core_radius;
                    if tau <= t_core || core_radius == 0.0 {
                        return y0 * (1.0 - tau / r).max(0.0);
                    }
                    (core_radius, tau - t_core)
                } else {
                    (r, tau)
                };
                y0 * (r_core / r * (-s / core_radius).exp())
            }
            LatentDynamics::Exponential { rate } => y0 * (-rate * tau).exp(),
        }
    }

    /// The task-space rollout in closed form, psi^-1(phi_tau(psi(x))).
    pub fn flow(&self, x: &Vector2<f64>, tau: f64) -> Vector2<f64> {
        self.bijection
            .inverse(&self.latent_flow(&self.bijection.forward(x), tau))
    }

    #[inline]
    fn velocity_real<T: Real>(&self, x: [T; 2]) -> [T; 2] {
        let (y, j) = self.bijection.forward_real(x);
        let g = self.dynamics.velocity(y);
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        [
            (j[1][1] * g[0] - j[0][1] * g[1]) / det,
            (j[0][0] * g[1] - j[1][0] * g[0]) / det,
        ]
    }
}

impl DynamicalSystem<2> for LatentDs {
    fn velocity(&self, x: &Vector2<f64>) -> Vector2<f64> {
        let f = self.velocity_real([x.x, x.y]);
        Vector2::new(f[0], f[1])
    }

    /// J_f by one forward-mode pass. The unit-speed field without a core is not differentiable
    /// at x* (it reaches x* in finite time at nonzero speed): NaN there. With a core, J_f jumps
    /// on the core's boundary; the one-sided value of the inner side is returned on it.
    fn jacobian(&self, x: &Vector2<f64>) -> Matrix2<f64> {
        if self.dynamics == (LatentDynamics::UnitSpeed { core_radius: 0.0 })
            && self.bijection.forward(x) == Vector2::zeros()
        {
            return Matrix2::repeat(f64::NAN);
        }
        let f = self.velocity_real(Dual::<2>::variables(&[x.x, x.y]));
        Matrix2::new(
            f[0].tangent[0],
            f[0].tangent[1],
            f[1].tangent[0],
            f[1].tangent[1],
        )
    }

    fn attractor(&self) -> &Vector2<f64> {
        self.bijection.attractor()
    }

    fn certificate(&self) -> &StabilityCertificate<2> {
        &self.certificate
    }
}
