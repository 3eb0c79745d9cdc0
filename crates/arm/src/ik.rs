//! Inverse kinematics of a TCP pose: damped least squares on the pose error, projected onto the
//! joint position limits (docs/math.md, "Arm: a configuration for a pose").

use crate::chain::{JointVector, SerialChain};
use crate::error::{check_finite, check_positive, Error};
use crate::limits::JointLimits;
use nalgebra::{Isometry3, Matrix6, Vector6};

/// Settings of [`solve_pose`]. Units: m, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct PoseSolveSettings {
    /// Most iterations before [`Error::Unreachable`].
    pub max_iterations: usize,
    /// Accepted TCP position error, m (> 0).
    pub position_tolerance: f64,
    /// Accepted orientation error (rotation angle of R_target R^T), rad (> 0).
    pub orientation_tolerance: f64,
    /// lambda: the damping of J^T (J J^T + lambda^2 I)^-1, in the Jacobian's units (> 0).
    pub damping: f64,
    /// The largest joint step of one iteration, rad (> 0): a longer step is scaled down.
    pub max_step: f64,
}

impl Default for PoseSolveSettings {
    /// 1000 iterations, 1e-6 m and 1e-6 rad, lambda = 0.05, steps of at most 0.2 rad.
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            position_tolerance: 1e-6,
            orientation_tolerance: 1e-6,
            damping: 0.05,
            max_step: 0.2,
        }
    }
}

impl PoseSolveSettings {
    /// These settings with [`PoseSolveSettings::max_iterations`] set to `max_iterations`.
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// These settings with [`PoseSolveSettings::position_tolerance`] set to `position_tolerance`.
    pub fn with_position_tolerance(mut self, position_tolerance: f64) -> Self {
        self.position_tolerance = position_tolerance;
        self
    }

    /// These settings with [`PoseSolveSettings::orientation_tolerance`] set to
    /// `orientation_tolerance`.
    pub fn with_orientation_tolerance(mut self, orientation_tolerance: f64) -> Self {
        self.orientation_tolerance = orientation_tolerance;
        self
    }

    /// These settings with [`PoseSolveSettings::damping`] set to `damping`.
    pub fn with_damping(mut self, damping: f64) -> Self {
        self.damping = damping;
        self
    }

    /// These settings with [`PoseSolveSettings::max_step`] set to `max_step`.
    pub fn with_max_step(mut self, max_step: f64) -> Self {
        self.max_step = max_step;
        self
    }
}

/// The pose error of the TCP at `q` against `target`, base frame: (p_target - p, log(R_target
/// R^T)) (linear first, the Jacobian's row order).
fn pose_error(
    chain: &SerialChain,
    q: &JointVector,
    target: &Isometry3<f64>,
) -> Result<(Vector6<f64>, crate::chain::Jacobian), Error> {
    let k = chain.kinematics(q)?;
    let dp = target.translation.vector - k.tcp.translation.vector;
    let dr = (target.rotation * k.tcp.rotation.inverse()).scaled_axis();
    let mut e = Vector6::zeros();
    e.fixed_rows_mut::<3>(0).copy_from(&dp);
    e.fixed_rows_mut::<3>(3).copy_from(&dr);
    Ok((e, k.jacobian))
}

/// A joint configuration within `limits` whose TCP pose is `target` to the settings'
/// tolerances, found from `seed` (docs/math.md, "Arm: a configuration for a pose"): the damped
/// least-squares step dq = J^T (J J^T + lambda^2 I)^-1 e on the base-frame pose error e,
/// scaled to at most `max_step`, then clamped to the position limits. Local: a seed near the
/// wanted posture (e.g. [`crate::fr3::HOME`]) picks the branch.
///
/// [`Error::Unreachable`] when the tolerances are not met within `max_iterations` (a pose out
/// of reach, or blocked by a joint limit), naming the remaining errors; [`Error::NotFinite`] for
/// a non-finite seed or target; [`Error::InvalidSetting`] for a setting out of range;
/// [`Error::OutsideLimits`] for a seed outside the limits.
pub fn solve_pose(
    chain: &SerialChain,
    limits: &JointLimits,
    seed: &JointVector,
    target: &Isometry3<f64>,
    settings: &PoseSolveSettings,
) -> Result<JointVector, Error> {
    check_finite("seed configuration", seed.iter())?;
    check_finite("target position", target.translation.vector.iter())?;
    check_finite(
        "target rotation",
        target.rotation.quaternion().coords.iter(),
    )?;
    check_positive("position tolerance", settings.position_tolerance)?;
    check_positive("orientation tolerance", settings.orientation_tolerance)?;
    check_positive("damping", settings.damping)?;
    check_positive("max step", settings.max_step)?;
    limits.validate()?;
    limits.check_position(seed)?;
    let lambda2 = settings.damping * settings.damping;
    let mut q = *seed;
    let (mut e, mut jacobian) = pose_error(chain, &q, target)?;
    let mut iterations = 0;
    for _ in 0..settings.max_iterations {
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if dp <= settings.position_tolerance && dr <= settings.orientation_tolerance {
            return Ok(q);
        }
        let jjt = jacobian * jacobian.transpose() + Matrix6::identity() * lambda2;
        let Some(y) = jjt.cholesky().map(|c| c.solve(&e)) else {
            break;
        };
        let mut dq = jacobian.transpose() * y;
        let largest = dq.amax();
        if largest > settings.max_step {
            dq *= settings.max_step / largest;
        }
        q += dq;
        for i in 0..crate::JOINTS {
            q[i] = q[i].clamp(limits.lower[i], limits.upper[i]);
        }
        (e, jacobian) = pose_error(chain, &q, target)?;
        iterations += 1;
    }
    let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
    if dp <= settings.position_tolerance && dr <= settings.orientation_tolerance {
        return Ok(q);
    }
    Err(Error::Unreachable {
        position_error: dp,
        orientation_error: dr,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::fr3;

    #[test]
    fn recovers_a_configuration_from_its_pose() {
        let chain = SerialChain::fr3();
        let limits = JointLimits::fr3();
        let home = JointVector::from(fr3::HOME);
        let wanted = home + JointVector::from([0.3, -0.2, 0.25, 0.3, -0.2, 0.3, 0.4]);
        let target = chain.tcp_pose(&wanted).unwrap();
        let q = solve_pose(
            &chain,
            &limits,
            &home,
            &target,
            &PoseSolveSettings::default(),
        )
        .unwrap();
        let reached = chain.tcp_pose(&q).unwrap();
        assert!((reached.translation.vector - target.translation.vector).norm() <= 1e-6);
        assert!(reached.rotation.angle_to(&target.rotation) <= 1e-6);
        assert!(limits.contains(&q));
    }

    #[test]
    fn a_pose_out_of_reach_is_a_typed_error() {
        let chain = SerialChain::fr3();
        let limits = JointLimits::fr3();
        let home = JointVector::from(fr3::HOME);
        let mut target = chain.tcp_pose(&home).unwrap();
        target.translation.vector.x += 2.0;
        let err = solve_pose(
            &chain,
            &limits,
            &home,
            &target,
            &PoseSolveSettings::default().with_max_iterations(200),
        )
        .unwrap_err();
        let Error::Unreachable { position_error, .. } = err else {
            panic!("{err:?}")
        };
        assert!(position_error > 0.5, "{position_error}");
    }

    #[test]
    fn bad_input_is_refused() {
        let chain = SerialChain::fr3();
        let limits = JointLimits::fr3();
        let home = JointVector::from(fr3::HOME);
        let mut target = chain.tcp_pose(&home).unwrap();
        let s = PoseSolveSettings::default();
        assert!(matches!(
            solve_pose(&chain, &limits, &home, &target, &s.with_damping(0.0)),
            Err(Error::InvalidSetting { .. })
        ));
        let mut outside = home;
        outside[3] = 0.5;
        assert!(matches!(
            solve_pose(&chain, &limits, &outside, &target, &s),
            Err(Error::OutsideLimits { joint: 4, .. })
        ));
        target.translation.vector.y = f64::NAN;
        assert!(matches!(
            solve_pose(&chain, &limits, &home, &target, &s),
            Err(Error::NotFinite { .. })
        ));
    }
}
