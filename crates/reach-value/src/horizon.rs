//! The truncation horizon T(x) (Assumption 2, Eq. tfin) and the h_eta cap.

use crate::Error;
use ds_models::StabilityCertificate;
use nalgebra::SVector;

/// Which formula gives T(x).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HorizonRule {
    /// The time-consistent Lyapunov-level horizon of MATH-NOTES ("Horizon"):
    /// T(x) = max(0, (1/alpha_L) ln(V_L(x) / (c1 eta^2))). It equals Eq. (tfin) when P = I, is never
    /// longer, still guarantees ||phi_t(x) - x*|| <= eta for t >= T(x), and T(phi_t x) <= T(x) - t,
    /// so V is non-decreasing along the nominal flow. The default.
    #[default]
    LyapunovLevel,
    /// The paper's Eq. (tfin): T(x) = (2/alpha_L) ln(sqrt(c2/c1) ||x - x*|| / eta), clamped at 0.
    /// With P != I it is not time-consistent (V can drift along a nominally safe trajectory).
    PaperTfin,
}

/// Whether V is capped at h_eta (MATH-NOTES, "Horizon").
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
pub struct Horizon {
    /// The formula for T(x).
    pub rule: HorizonRule,
    /// eta > 0: radius of the terminal ball around the attractor (state length unit).
    pub eta: f64,
}

impl Default for Horizon {
    /// The Lyapunov-level rule with eta = 0.01.
    fn default() -> Self {
        Self {
            rule: HorizonRule::LyapunovLevel,
            eta: 0.01,
        }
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

    /// T(x) and grad T(x) for the certificate of the DS.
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
        match self.rule {
            HorizonRule::LyapunovLevel => {
                let v = certificate.lyapunov(x);
                let level = certificate.c1() * self.eta * self.eta;
                if v <= level {
                    return zero;
                }
                HorizonTime {
                    time: (v / level).ln() / alpha,
                    gradient: certificate.lyapunov_gradient(x) / (alpha * v),
                }
            }
            HorizonRule::PaperTfin => {
                let e = x - certificate.attractor();
                let r2 = e.norm_squared();
                let ratio = (certificate.c2() / certificate.c1()).sqrt() * r2.sqrt() / self.eta;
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
