//! Damped least-squares resolution of an end-effector twist into joint velocities, with a
//! null-space posture term (docs/math.md, "Arm: twist to joint velocities").

use crate::chain::{Jacobian, JointVector, JOINTS};
use crate::error::{check_finite, check_positive, Error};
use crate::fr3;
use crate::limits::JointLimits;
use crate::twist::Twist;
use nalgebra::{Matrix6, SMatrix, SymmetricEigen, Vector6};

/// Settings of [`Resolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ResolutionSettings {
    /// epsilon: the smallest singular value of J below which damping starts (units of J: m or
    /// m/rad for the linear rows, 1 for the angular rows; > 0).
    pub singular_threshold: f64,
    /// lambda_max: the damping at a singularity (same units; > 0).
    pub max_damping: f64,
    /// q_p: the posture the null-space term pulls toward, rad.
    pub posture: JointVector,
    /// k_p: the posture gain, 1/s (>= 0; 0 turns the term off).
    pub posture_gain: f64,
}

impl Default for ResolutionSettings {
    /// epsilon = lambda_max = 0.05 (the range 0.01-0.1 of Chiaverini, Siciliano and Egeland,
    /// "Review of the damped least-squares inverse kinematics with experiments on an industrial
    /// robot manipulator", IEEE TCST 1994, scaled to a 1 m arm), the FR3 home posture, gain 1/s.
    fn default() -> Self {
        Self {
            singular_threshold: 0.05,
            max_damping: 0.05,
            posture: JointVector::from(fr3::HOME),
            posture_gain: 1.0,
        }
    }
}

impl ResolutionSettings {
    /// These settings with [`ResolutionSettings::singular_threshold`] set to `singular_threshold`.
    pub fn with_singular_threshold(mut self, singular_threshold: f64) -> Self {
        self.singular_threshold = singular_threshold;
        self
    }
    /// These settings with [`ResolutionSettings::max_damping`] set to `max_damping`.
    pub fn with_max_damping(mut self, max_damping: f64) -> Self {
        self.max_damping = max_damping;
        self
    }
    /// These settings with [`ResolutionSettings::posture`] set to `posture`.
    pub fn with_posture(mut self, posture: JointVector) -> Self {
        self.posture = posture;
        self
    }
    /// These settings with [`ResolutionSettings::posture_gain`] set to `posture_gain`.
    pub fn with_posture_gain(mut self, posture_gain: f64) -> Self {
        self.posture_gain = posture_gain;
        self
    }
}

/// The joint velocities resolved from one twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    /// dq, rad/s, within the velocity limits.
    pub joint_velocity: JointVector,
    /// s in (0, 1]: the factor dq was scaled by to meet the velocity limits (1: not scaled).
    pub scale: f64,
    /// lambda: the damping used.
    pub damping: f64,
    /// sigma_min: the smallest singular value of J.
    pub smallest_singular_value: f64,
}

/// Damped least-squares resolution with a null-space posture term and velocity-limit scaling
/// (docs/math.md, "Arm: twist to joint velocities"):
///
/// dq = s [ J^T (J J^T + lambda^2 I)^-1 xi + (I - J^T (J J^T + lambda^2 I)^-1 J) k_p (q_p - q) ],
///
/// lambda^2 = (1 - (sigma_min / epsilon)^2) lambda_max^2 while sigma_min < epsilon, else 0, and
/// s = min(1, min_i dq_max_i / |dq_i|), which keeps the direction of dq.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolver {
    settings: ResolutionSettings,
    velocity: JointVector,
}

impl Resolver {
    /// Checks the settings and takes the velocity limits of `limits`.
    pub fn new(settings: ResolutionSettings, limits: &JointLimits) -> Result<Self, Error> {
        check_positive("singular_threshold", settings.singular_threshold)?;
        check_positive("max_damping", settings.max_damping)?;
        check_finite("posture", settings.posture.iter())?;
        if !settings.posture_gain.is_finite() {
            return Err(Error::NotFinite {
                what: "posture_gain",
            });
        }
        if settings.posture_gain < 0.0 {
            return Err(Error::InvalidSetting {
                what: "posture_gain",
                value: settings.posture_gain,
                range: ">= 0",
            });
        }
        limits.validate()?;
        Ok(Self {
            settings,
            velocity: limits.velocity,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &ResolutionSettings {
        &self.settings
    }

    /// Resolves `twist` (TCP linear and angular velocity, base frame) at configuration `q` with
    /// Jacobian `jacobian` (from [`crate::SerialChain::kinematics`] at the same `q`). Allocation-free.
    pub fn resolve(
        &self,
        jacobian: &Jacobian,
        q: &JointVector,
        twist: &Twist,
    ) -> Result<Resolution, Error> {
        self.resolve_with_posture(jacobian, q, twist, 1.0)
    }

    /// [`Resolver::resolve`] with the posture term weighted by `posture_weight` in [0, 1]
    /// (k_p replaced by `posture_weight` k_p): 0 resolves the twist alone, so a zero twist
    /// gives zero joint velocities (a stop brings every joint to rest, not only the TCP).
    pub fn resolve_with_posture(
        &self,
        jacobian: &Jacobian,
        q: &JointVector,
        twist: &Twist,
        posture_weight: f64,
    ) -> Result<Resolution, Error> {
        if !(0.0..=1.0).contains(&posture_weight) {
            return Err(Error::InvalidSetting {
                what: "posture_weight",
                value: posture_weight,
                range: "[0, 1]",
            });
        }
        check_finite("Jacobian", jacobian.iter())?;
        check_finite("joint positions", q.iter())?;
        check_finite("twist", twist.linear.iter().chain(twist.angular.iter()))?;
        let s = &self.settings;
        let jjt: Matrix6<f64> = jacobian * jacobian.transpose();
        let eigen = SymmetricEigen::new(jjt);
        let smallest = eigen.eigenvalues.min().max(0.0).sqrt();
        let ratio = smallest / s.singular_threshold;
        let damping2 = if ratio >= 1.0 {
            0.0
        } else {
            (1.0 - ratio * ratio) * s.max_damping * s.max_damping
        };
        // (J J^T + lambda^2 I)^-1 = U diag(1 / (sigma_k^2 + lambda^2)) U^T. With lambda = 0 every
        // sigma_k >= epsilon > 0, so no division by zero.
        let mut inverse = Matrix6::<f64>::zeros();
        for k in 0..6 {
            let u = eigen.eigenvectors.column(k);
            inverse += (u * u.transpose()) / (eigen.eigenvalues[k].max(0.0) + damping2);
        }
        let pseudo: SMatrix<f64, JOINTS, 6> = jacobian.transpose() * inverse;
        let xi = Vector6::new(
            twist.linear.x,
            twist.linear.y,
            twist.linear.z,
            twist.angular.x,
            twist.angular.y,
            twist.angular.z,
        );
        let mut dq = pseudo * xi;
        let gain = s.posture_gain * posture_weight;
        if gain > 0.0 {
            let null = SMatrix::<f64, JOINTS, JOINTS>::identity() - pseudo * jacobian;
            dq += null * ((s.posture - q) * gain);
        }
        let mut scale = 1.0_f64;
        for i in 0..JOINTS {
            let speed = dq[i].abs();
            if speed > self.velocity[i] {
                scale = scale.min(self.velocity[i] / speed);
            }
        }
        if scale < 1.0 {
            dq *= scale;
            // Rounding can leave a joint a few ulp above its limit: clamp (changes nothing else).
            for i in 0..JOINTS {
                dq[i] = dq[i].clamp(-self.velocity[i], self.velocity[i]);
            }
        }
        if !dq.iter().all(|v| v.is_finite()) {
            return Err(Error::NotFinite {
                what: "resolved joint velocity",
            });
        }
        Ok(Resolution {
            joint_velocity: dq,
            scale,
            damping: damping2.sqrt(),
            smallest_singular_value: smallest,
        })
    }
}
