//! The truncation horizon T(x) (Assumption 2, Eq. tfin) and the h_eta cap.

use crate::Error;
use ds_models::StabilityCertificate;
use nalgebra::SVector;

/// Which formula gives T(x).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HorizonRule {
    /// The time-consistent Lyapunov-level horizon (docs/math.md, "Horizon"):
    /// T(x) = max(0, (1/alpha_L) ln(V_L(x) / l)) with l = c1 eta^2 for a quadratic V_L and
    /// l = min of V_L on the eta-sphere for a learned one (issue "Neural ODE"; see
    /// `StabilityCertificate::terminal_level`). It equals Eq. (tfin) when P = I, is never
    /// longer, still guarantees ||phi_t(x) - x*|| <= eta for t >= T(x), and T(phi_t x) <= T(x) - t,
    /// so V is non-decreasing along the nominal flow. The default.
    #[default]
    LyapunovLevel,
    /// The paper's Eq. (tfin): T(x) = (2/alpha_L) ln(sqrt(c2/c1) ||x - x*|| / eta), clamped at 0.
    /// Needs a quadratic V_L (c2).
    /// With P != I it is not time-consistent (V can drift along a nominally safe trajectory).
    PaperTfin,
}

/// Whether V is capped at h_eta (docs/math.md, "The h_eta cap").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HorizonCap {
    /// V(x) = min(min over [0, T(x)] of h(phi_tau x), h_eta) with h_eta the safety function's lower
    /// bound of h on the eta-ball (`SafetyFunction::lower_bound_on_ball`). This keeps the safe set,
    /// equals min(V_infinite, h_eta), and is exactly non-decreasing along the nominal flow. The
    /// default.
    #[default]
    EtaBall,
    /// No cap: the paper's Eq. (truncated-value) as written.
    Off,
}

/// The truncation horizon: a rule and the radius eta of the ball around x* that the rollout must
/// have entered (Assumption 2).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Horizon {
    /// The formula for T(x).
    pub rule: HorizonRule,
    /// eta > 0: radius of the terminal ball around the attractor (state length unit).
    pub eta: f64,
}

impl Default for Horizon {
    /// The Lyapunov-level rule with eta = 0.01 (state length unit), the paper's experiments.
    fn default() -> Self {
        Self {
            rule: HorizonRule::LyapunovLevel,
            eta: 0.01,
        }
    }
}

impl Horizon {
    /// This horizon with [`Horizon::rule`] set to `rule`.
    pub fn with_rule(mut self, rule: HorizonRule) -> Self {
        self.rule = rule;
        self
    }
    /// This horizon with [`Horizon::eta`] set to `eta` (state length unit).
    pub fn with_eta(mut self, eta: f64) -> Self {
        self.eta = eta;
        self
    }
}

/// T(x) with its gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HorizonTime<const N: usize> {
    /// T(x) in seconds, >= 0.
    pub time: f64,
    /// grad T(x) (zero where T is clamped at 0).
    pub gradient: SVector<f64, N>,
}

impl Horizon {
    /// Checks eta.
    pub fn validate(&self) -> Result<(), Error> {
        if !self.eta.is_finite() {
            return Err(Error::NotFinite {
                what: "horizon eta",
            });
        }
        if self.eta <= 0.0 {
            return Err(Error::NotPositive {
                what: "horizon eta",
                value: self.eta,
            });
        }
        Ok(())
    }

    /// Binds the horizon to a certificate: computes, once, what T(x) needs that does not depend
    /// on x (the terminal level l, docs/math.md "Horizon" and "Terminal level of a learned V_L"; for a learned V_L the minimum of V_L on
    /// the eta-sphere, which may take a few milliseconds). The paper's rule needs c2 and is
    /// refused for a learned V_L with [`Error::HorizonNeedsQuadratic`].
    pub fn bind<const N: usize>(
        &self,
        certificate: &StabilityCertificate<N>,
    ) -> Result<BoundHorizon, Error> {
        self.validate()?;
        let condition = match (self.rule, certificate.c2()) {
            (HorizonRule::PaperTfin, None) => return Err(Error::HorizonNeedsQuadratic),
            (_, c2) => c2.map_or(f64::NAN, |c2| (c2 / certificate.c1()).sqrt()),
        };
        let level = certificate.terminal_level(self.eta);
        if !(level.is_finite() && level > 0.0) {
            return Err(Error::NotPositive {
                what: "terminal Lyapunov level",
                value: level,
            });
        }
        Ok(BoundHorizon {
            horizon: *self,
            level,
            condition,
        })
    }
}

/// A [`Horizon`] bound to one certificate by [`Horizon::bind`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundHorizon {
    horizon: Horizon,
    level: f64,
    condition: f64,
}

impl BoundHorizon {
    /// The horizon settings.
    pub fn horizon(&self) -> &Horizon {
        &self.horizon
    }

    /// The terminal level l: {V_L <= l} lies in the eta-ball.
    pub fn terminal_level(&self) -> f64 {
        self.level
    }

    /// T(x) and grad T(x) for the certificate this horizon was bound to.
    #[inline]
    pub fn time<const N: usize>(
        &self,
        certificate: &StabilityCertificate<N>,
        x: &SVector<f64, N>,
    ) -> HorizonTime<N> {
        let alpha = certificate.decay_rate();
        let zero = HorizonTime {
            time: 0.0,
            gradient: SVector::zeros(),
        };
        match self.horizon.rule {
            HorizonRule::LyapunovLevel => {
                let (v, g) = certificate.lyapunov_and_gradient(x);
                if v <= self.level {
                    return zero;
                }
                HorizonTime {
                    time: (v / self.level).ln() / alpha,
                    gradient: g / (alpha * v),
                }
            }
            HorizonRule::PaperTfin => {
                let e = x - certificate.attractor();
                let r2 = e.norm_squared();
                let ratio = self.condition * r2.sqrt() / self.horizon.eta;
                if ratio <= 1.0 {
                    return zero;
                }
                HorizonTime {
                    time: 2.0 / alpha * ratio.ln(),
                    gradient: e * (2.0 / (alpha * r2)),
                }
            }
        }
    }
}
