//! The spiral DS of the paper's Sec. "Spiral DS".

use crate::{check_finite_matrix, DynamicalSystem, Error, Flow, FlowWindow, StabilityCertificate};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use std::ops::ControlFlow;

/// Settings of [`SpiralDs`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct SpiralSettings {
    /// sigma > 0: radial decay rate (1/s).
    pub decay_rate: f64,
    /// omega: angular rate (rad/s); omega > 0 turns clockwise (docs/math.md, "Conventions").
    pub angular_rate: f64,
    /// x*: the attractor.
    pub attractor: Vector2<f64>,
}

impl Default for SpiralSettings {
    /// The spiral of the paper's analytical figures: sigma = 0.5 1/s, omega = 2 rad/s, x* = 0.
    fn default() -> Self {
        Self {
            decay_rate: 0.5,
            angular_rate: 2.0,
            attractor: Vector2::zeros(),
        }
    }
}

impl SpiralSettings {
    /// These settings with [`SpiralSettings::decay_rate`] set to `decay_rate`.
    pub fn with_decay_rate(mut self, decay_rate: f64) -> Self {
        self.decay_rate = decay_rate;
        self
    }
    /// These settings with [`SpiralSettings::angular_rate`] set to `angular_rate`.
    pub fn with_angular_rate(mut self, angular_rate: f64) -> Self {
        self.angular_rate = angular_rate;
        self
    }
    /// These settings with [`SpiralSettings::attractor`] set to `attractor`.
    pub fn with_attractor(mut self, attractor: Vector2<f64>) -> Self {
        self.attractor = attractor;
        self
    }
}

/// The spiral x_dot = A (x - x*), A = [[-sigma, omega], [-omega, -sigma]], with the closed-form flow
/// phi_tau(x) = x* + e^{-sigma tau} R(-omega tau) (x - x*) (paper, Sec. "Spiral DS"; R the
/// counter-clockwise rotation). Its certificate is P = I, alpha_L = 2 sigma, c1 = c2 = 1.
#[derive(Clone, Debug, PartialEq)]
pub struct SpiralDs {
    settings: SpiralSettings,
    a: Matrix2<f64>,
    /// ||A||_2 = sqrt(sigma^2 + omega^2).
    norm: f64,
    certificate: StabilityCertificate<2>,
}

impl SpiralDs {
    /// A spiral; sigma must be positive and everything finite.
    pub fn new(settings: SpiralSettings) -> Result<Self, Error> {
        check_finite_matrix("attractor", &settings.attractor)?;
        if !settings.decay_rate.is_finite() || !settings.angular_rate.is_finite() {
            return Err(Error::NotFinite {
                what: "spiral rates",
            });
        }
        if settings.decay_rate <= 0.0 {
            return Err(Error::UnstableSystem {
                max_real_part: -settings.decay_rate,
            });
        }
        let (s, w) = (settings.decay_rate, settings.angular_rate);
        let a = Matrix2::new(-s, w, -w, -s);
        let certificate =
            StabilityCertificate::new(settings.attractor, Matrix2::identity(), 2.0 * s)?;
        certificate.check_linear(&a)?;
        Ok(Self {
            settings,
            a,
            norm: s.hypot(w),
            certificate,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &SpiralSettings {
        &self.settings
    }

    /// A.
    pub fn system_matrix(&self) -> &Matrix2<f64> {
        &self.a
    }

    /// e^{A tau} = e^{-sigma tau} [[cos w tau, sin w tau], [-sin w tau, cos w tau]].
    #[inline]
    fn propagator(&self, tau: f64) -> Matrix2<f64> {
        let (s, c) = (self.settings.angular_rate * tau).sin_cos();
        let g = (-self.settings.decay_rate * tau).exp();
        Matrix2::new(g * c, g * s, -g * s, g * c)
    }
}

impl DynamicalSystem<2> for SpiralDs {
    #[inline]
    fn velocity(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        self.a * (x - self.settings.attractor)
    }
    #[inline]
    fn jacobian(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        self.a
    }
    fn attractor(&self) -> &SVector<f64, 2> {
        &self.settings.attractor
    }
    fn certificate(&self) -> &StabilityCertificate<2> {
        &self.certificate
    }
}

impl Flow<2> for SpiralDs {
    #[inline]
    fn flow(&self, x: &SVector<f64, 2>, tau: f64) -> SVector<f64, 2> {
        self.settings.attractor + self.propagator(tau) * (x - self.settings.attractor)
    }
    #[inline]
    fn sensitivity(&self, _x: &SVector<f64, 2>, tau: f64) -> SMatrix<f64, 2, 2> {
        self.propagator(tau)
    }
    #[inline]
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, 2>,
        tau: f64,
    ) -> (SVector<f64, 2>, SMatrix<f64, 2, 2>) {
        let propagator = self.propagator(tau);
        (
            self.settings.attractor + propagator * (x - self.settings.attractor),
            propagator,
        )
    }
    /// A is normal with ||A||_2 = a = sqrt(sigma^2 + omega^2) and ||e^{A s}|| = e^{-sigma s} <= 1
    /// for s >= 0: over [0, w] the speed is at most a ||y - x*||, the acceleration a times that,
    /// and the distance travelled w times the speed.
    #[inline]
    fn window(&self, y: &SVector<f64, 2>, width: f64) -> FlowWindow {
        let speed = self.norm * (y - self.settings.attractor).norm();
        FlowWindow {
            radius: width * speed,
            speed,
            acceleration: self.norm * speed,
        }
    }
    /// 1.5 / ||A||: the spiral's window bounds do not grow with the window (||e^{A s}|| <= 1), so
    /// its minimum search can start from longer intervals than a general linear flow's
    /// 1 / ||A|| (measured fastest on the benchmark of docs/benchmarks.md).
    fn time_scale(&self) -> f64 {
        1.5 / self.norm
    }
    fn sample_flow(
        &self,
        x: &SVector<f64, 2>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, 2>) -> ControlFlow<()>,
    ) {
        let propagator = self.propagator(step);
        let mut e = x - self.settings.attractor;
        for k in 0..count {
            if visit(k, &(self.settings.attractor + e)).is_break() {
                return;
            }
            e = propagator * e;
        }
    }
}
