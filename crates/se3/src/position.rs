//! The end-effector position on the goal chart, p(x_hat) = position of H_o Exp(x_hat), with its
//! exact Jacobian and proven Lipschitz and second-derivative bounds (docs/math.md, "End-effector
//! position on the goal chart").

use crate::{hat, rotation_part, translation_part};
use nalgebra::{Isometry3, Matrix3, Matrix3x6, Vector3, Vector6};

/// Below this squared angle the four coefficients of [`position_coefficients`] are summed from
/// their Taylor series (2 rad: the closed forms' cancellation stays below about 10 ulp above it,
/// and the series' truncation is below 1e-22 relative below it).
pub const SERIES_THRESHOLD_SQUARED: f64 = 4.0;

/// Terms of each series (k = 0..SERIES_TERMS): the first term left out is below
/// 4^16 / 34! < 1e-28 at the threshold.
const SERIES_TERMS: usize = 16;

/// The coefficients of J_l(phi) rho = rho + a phi x rho + b phi x (phi x rho) and of its
/// derivative in phi, as functions of theta^2 = |phi|^2:
/// a = (1 - cos t) / t^2, b = (t - sin t) / t^3, a'(t) / t and b'(t) / t, with
/// a'(t) / t = (t sin t - 2 (1 - cos t)) / t^4 and
/// b'(t) / t = (t (1 - cos t) - 3 (t - sin t)) / t^5.
/// Below [`SERIES_THRESHOLD_SQUARED`] all four come from their series
/// a = sum_k (-1)^k t^2k / (2k + 2)!, b = sum_k (-1)^k t^2k / (2k + 3)!,
/// a'/t = sum_{k>=1} (-1)^k 2k t^(2k-2) / (2k + 2)! = -1/12 + t^2/180 - t^4/6720 + ...,
/// b'/t = sum_{k>=1} (-1)^k 2k t^(2k-2) / (2k + 3)! = -1/60 + t^2/1260 - t^4/60480 + ...,
/// so small angles keep full relative precision.
pub fn position_coefficients(theta2: f64) -> [f64; 4] {
    if theta2 < SERIES_THRESHOLD_SQUARED {
        // term_k = (-1)^k t^2k / (2k + 2)!; the b series is term_k / (2k + 3).
        let (mut a, mut b, mut da, mut db) = (0.0, 0.0, 0.0, 0.0);
        let mut power = 1.0; // (-1)^k t^2k
        let mut factorial = 2.0; // (2k + 2)!
        let mut previous_power = 0.0; // (-1)^(k-1) t^(2k-2) ... times -1 gives the sign
        for k in 0..SERIES_TERMS {
            let kf = k as f64;
            let ta = power / factorial;
            let tb = ta / (2.0 * kf + 3.0);
            a += ta;
            b += tb;
            if k >= 1 {
                // (-1)^k 2k t^(2k-2) = -2k (-1)^(k-1) t^(2k-2).
                let d = -2.0 * kf * previous_power;
                da += d / factorial;
                db += d / (factorial * (2.0 * kf + 3.0));
            }
            previous_power = power;
            power *= -theta2;
            factorial *= (2.0 * kf + 3.0) * (2.0 * kf + 4.0);
        }
        [a, b, da, db]
    } else {
        let t = theta2.sqrt();
        let (s, c) = t.sin_cos();
        let one_minus_cos = 1.0 - c;
        let t_minus_sin = t - s;
        let t4 = theta2 * theta2;
        [
            one_minus_cos / theta2,
            t_minus_sin / (theta2 * t),
            (t * s - 2.0 * one_minus_cos) / t4,
            (t * one_minus_cos - 3.0 * t_minus_sin) / (t4 * t),
        ]
    }
}

/// p(x_hat) = t_o + R_o J_l(phi) rho, the position of H_o Exp(x_hat) (translation first,
/// x_hat = (rho, phi)). Total on finite input (NaN in, NaN out).
pub fn chart_position(goal: &Isometry3<f64>, x_hat: &Vector6<f64>) -> Vector3<f64> {
    let (rho, phi) = (translation_part(x_hat), rotation_part(x_hat));
    let [a, b, _, _] = position_coefficients(phi.norm_squared());
    let pr = phi.cross(&rho);
    let local = rho + a * pr + b * phi.cross(&pr);
    goal.rotation * local + goal.translation.vector
}

/// p(x_hat) and its exact 3 x 6 Jacobian dp / dx_hat = R_o [J_l(phi), d(J_l(phi) rho) / dphi]
/// with d(J_l(phi) rho) / dphi = (a'/t) (phi x rho) phi^T - a rho^ + (b'/t) (phi x (phi x rho))
/// phi^T + b ((phi . rho) I + phi rho^T - 2 rho phi^T) (docs/math.md, "End-effector position on
/// the goal chart").
pub fn chart_position_and_jacobian(
    goal: &Isometry3<f64>,
    x_hat: &Vector6<f64>,
) -> (Vector3<f64>, Matrix3x6<f64>) {
    let (rho, phi) = (translation_part(x_hat), rotation_part(x_hat));
    let [a, b, da, db] = position_coefficients(phi.norm_squared());
    let pr = phi.cross(&rho);
    let ppr = phi.cross(&pr);
    let local = rho + a * pr + b * ppr;
    let p_hat = hat(&phi);
    let d_rho = Matrix3::identity() + a * p_hat + b * p_hat * p_hat;
    let d_phi = (da * pr + db * ppr) * phi.transpose() - a * hat(&rho)
        + b * (Matrix3::identity() * phi.dot(&rho) + phi * rho.transpose()
            - 2.0 * rho * phi.transpose());
    let r = goal.rotation.to_rotation_matrix().into_inner();
    let mut jacobian = Matrix3x6::zeros();
    jacobian
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(r * d_rho));
    jacobian
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(r * d_phi));
    (goal.rotation * local + goal.translation.vector, jacobian)
}

/// A bound of ||dp / dx_hat||_2 at every chart point whose translation part has norm at most
/// `rho_max`: sqrt(1 + rho_max^2 / 4) (<= 1 + rho_max / 2). From ||J_l(phi)|| <= 1 and
/// ||d(J_l(phi) rho) / dphi|| <= ||rho|| / 2 (docs/math.md, "End-effector position on the goal
/// chart"); rounded up by a relative 1e-12.
#[inline]
pub fn position_lipschitz(rho_max: f64) -> f64 {
    (1.0 + 0.25 * rho_max * rho_max).sqrt() * (1.0 + 1e-12)
}

/// A bound M of the second derivative of p, ||D^2 p(x_hat)[v, v]|| <= M ||v||^2, at every chart
/// point whose translation part has norm at most `rho_max`: the largest eigenvalue
/// (m / 2 + sqrt(m^2 / 4 + 1)) / 2 of [[m / 2, 1 / 2], [1 / 2, 0]], m = rho_max, from
/// ||d^2(J_l rho) / dphi^2|| <= ||rho|| / 2 and ||d(J_l(phi) v) / dphi|| <= ||v|| / 2
/// (docs/math.md, "End-effector position on the goal chart"); rounded up by a relative 1e-12.
#[inline]
pub fn position_second_derivative_bound(rho_max: f64) -> f64 {
    let h = 0.5 * rho_max;
    0.5 * (h + (h * h + 1.0).sqrt()) * (1.0 + 1e-12)
}

/// The largest ||rho|| over the chart ball of `radius` around `centre`: ||rho_c|| + radius.
#[inline]
pub fn translation_reach(centre: &Vector6<f64>, radius: f64) -> f64 {
    translation_part(centre).norm() + radius
}
