//! SE(3) poses for pose-space motion policies (the paper's Sec. "SE(3) Reachability"): the
//! exponential and logarithm of SO(3) and SE(3), their left and right Jacobians, and the goal
//! chart x_hat = Log(H_o^-1 H) in R^6 with the maps between a chart velocity and the twists a
//! robot takes (docs/math.md, "SE(3) charts"), and the end-effector position p(x_hat) on the chart
//! with its Jacobian and proven Lipschitz bounds (docs/math.md, "End-effector position on the goal
//! chart").
//!
//! Conventions (those of Barfoot's "State Estimation for Robotics", Ch. 7):
//! - a chart vector or twist is xi = (rho, phi) in R^6, **translation first**: rho (m), phi a
//!   rotation vector (rad);
//! - Exp(xi) = (R, t) with R = exp(phi^) and t = J_l(phi) rho;
//! - the left Jacobian J_l and the right one J_r = J_l(-xi) are defined by
//!   Exp(xi + d) ~ Exp(J_l(xi) d) Exp(xi) ~ Exp(xi) Exp(J_r(xi) d) to first order in d;
//! - a body twist is H^-1 H_dot = (v_b, w_b) (the origin's velocity and the angular velocity,
//!   both in the moving frame); the base-frame twist the arm's shaper takes is (p_dot, w) with
//!   p_dot = R v_b and w = R w_b ([`BaseTwist`]).
//!
//! Log returns rotation angles in [0, pi]; the chart is discontinuous where the angle crosses
//! pi (a rotation by pi has two rotation vectors), and its Jacobians J_l^-1, J_r^-1 are regular on
//! angles below 2 pi. Near zero every coefficient is evaluated by its Taylor series, so
//! small-angle poses (the goal's neighbourhood) keep full relative precision.
//!
//! Pure maths: no I/O, no allocation. The low-level functions are total on finite input (NaN in,
//! NaN out); [`GoalChart`] checks its input and returns a typed [`Error`].
//!
//! # Examples
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
//! use se3::GoalChart;
//!
//! let goal = Isometry3::from_parts(
//!     Translation3::new(0.5, 0.0, 0.3),
//!     UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
//! );
//! let chart = GoalChart::new(goal)?;
//! let pose = goal * se3::exp(&Vector6::new(0.1, -0.05, 0.02, 0.0, 0.2, 0.1));
//! let x_hat = chart.chart(&pose)?;
//! assert!((chart.pose(&x_hat)?.translation.vector - pose.translation.vector).norm() < 1e-12);
//! // A chart velocity towards the goal, as the end-effector twist in the base frame.
//! let twist = chart.base_twist(&x_hat, &(-x_hat))?;
//! assert!(twist.linear.dot(&(goal.translation.vector - pose.translation.vector)) > 0.0);
//! # Ok::<(), se3::Error>(())
//! ```

mod chart;
mod error;
mod position;
mod so3;

pub use chart::{BaseTwist, GoalChart};
pub use error::Error;
pub use position::{
    chart_position, chart_position_and_jacobian, position_coefficients, position_lipschitz,
    position_second_derivative_bound, translation_reach, SERIES_THRESHOLD_SQUARED,
};
pub use so3::{hat, so3_exp, so3_left_jacobian, so3_left_jacobian_inverse, so3_log};

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, Vector3, Vector6};

/// The translation part rho of a chart vector or twist (translation first).
#[inline]
pub fn translation_part(xi: &Vector6<f64>) -> Vector3<f64> {
    xi.fixed_rows::<3>(0).into_owned()
}

/// The rotation part phi of a chart vector or twist.
#[inline]
pub fn rotation_part(xi: &Vector6<f64>) -> Vector3<f64> {
    xi.fixed_rows::<3>(3).into_owned()
}

/// (rho, phi) as one vector.
#[inline]
pub fn join(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// Exp: R^6 -> SE(3), (rho, phi) -> (exp(phi^), J_l(phi) rho).
pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let phi = rotation_part(xi);
    let t = so3_left_jacobian(&phi) * translation_part(xi);
    Isometry3::from_parts(Translation3::from(t), so3_exp(&phi))
}

/// Log: SE(3) -> R^6, the inverse of [`exp`] with the rotation angle in [0, pi].
pub fn log(h: &Isometry3<f64>) -> Vector6<f64> {
    let phi = so3_log(&h.rotation);
    let rho = so3_left_jacobian_inverse(&phi) * h.translation.vector;
    join(&rho, &phi)
}

/// The adjoint Ad_H = [[R, t^ R], [0, R]] (translation first): Ad_H xi is the twist xi of the
/// frame H expressed in the frame H is given in.
pub fn adjoint(h: &Isometry3<f64>) -> Matrix6<f64> {
    let r = h.rotation.to_rotation_matrix().into_inner();
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(hat(&h.translation.vector) * r));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// Barfoot's Q(rho, phi), the upper-right block of the SE(3) left Jacobian (eq. 7.86 of the
/// book), with its coefficients by Taylor series at small angles.
fn q_block(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let (c1, c2, c3) = if theta2 < 1e-6 {
        // Series to theta^4: the truncation error is below 1e-18 relative at theta^2 < 1e-6.
        (
            1.0 / 6.0 - theta2 / 120.0 + theta2 * theta2 / 5040.0,
            1.0 / 24.0 - theta2 / 720.0 + theta2 * theta2 / 40320.0,
            1.0 / 120.0 - theta2 / 2520.0 + theta2 * theta2 / 120960.0,
        )
    } else {
        let theta = theta2.sqrt();
        let (s, c) = theta.sin_cos();
        (
            (theta - s) / (theta2 * theta),
            (theta2 + 2.0 * c - 2.0) / (2.0 * theta2 * theta2),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * theta2 * theta2 * theta),
        )
    };
    let p = hat(phi);
    let r = hat(rho);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    0.5 * r + c1 * (pr + rp + prp) + c2 * (p * pr + rp * p - 3.0 * prp) + c3 * (prp * p + p * prp)
}

/// The SE(3) left Jacobian J_l(xi) = [[J, Q], [0, J]], J the SO(3) left Jacobian of phi.
pub fn left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    let (rho, phi) = (translation_part(xi), rotation_part(xi));
    let j = so3_left_jacobian(&phi);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&q_block(&rho, &phi));
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    out
}

/// J_l(xi)^-1 = [[J^-1, -J^-1 Q J^-1], [0, J^-1]] (regular for rotation angles below 2 pi).
pub fn left_jacobian_inverse(xi: &Vector6<f64>) -> Matrix6<f64> {
    let (rho, phi) = (translation_part(xi), rotation_part(xi));
    let ji = so3_left_jacobian_inverse(&phi);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-ji * q_block(&rho, &phi) * ji));
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    out
}

/// The SE(3) right Jacobian J_r(xi) = J_l(-xi).
pub fn right_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    left_jacobian(&(-xi))
}

/// J_r(xi)^-1 = J_l(-xi)^-1.
pub fn right_jacobian_inverse(xi: &Vector6<f64>) -> Matrix6<f64> {
    left_jacobian_inverse(&(-xi))
}
