//! SO(3): exp, log and the left Jacobian with its inverse (docs/math.md, "SE(3) charts").

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The skew matrix v^ with v^ w = v x w.
#[inline]
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// exp(phi^) as a unit quaternion: the rotation by |phi| about phi / |phi|.
#[inline]
pub fn so3_exp(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}

/// The rotation vector of q, angle in [0, pi]. Computed as 2 atan2(|v|, |w|) v / |v| (q = (w, v),
/// w made non-negative), and 2 v / w for |v| < 1e-8 (the next term of the series, |v|^2 / 3, is
/// below the rounding of 1 there): nalgebra's
/// `scaled_axis` goes through acos(w), which loses all digits of angles below about 1e-8.
pub fn so3_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = q.quaternion();
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.vector())
    } else {
        (q.w, q.vector().into_owned())
    };
    let n = v.norm();
    let factor = if n < 1e-8 {
        // atan2(n, w) / n = (1 / w) (1 - n^2 / (3 w^2) + ...), w = 1 to rounding here.
        2.0 / w
    } else {
        2.0 * n.atan2(w) / n
    };
    v * factor
}

/// The SO(3) left Jacobian J(phi) = I + (1 - cos t) / t^2 phi^ + (t - sin t) / t^3 phi^ phi^,
/// t = |phi|; J(phi) rho is the translation of Exp((rho, phi)).
pub fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let (a, b) = if t2 < 1e-6 {
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        ((1.0 - c) / t2, (t - s) / (t2 * t))
    };
    let p = hat(phi);
    Matrix3::identity() + a * p + b * p * p
}

/// J(phi)^-1 = I - phi^ / 2 + (1 / t^2 - cot(t / 2) / (2 t)) phi^ phi^, regular for t < 2 pi
/// (the cot form stays accurate through t = pi, where (1 + cos t) / (2 t sin t) is 0 / 0).
pub fn so3_left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let b = if t2 < 1e-6 {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let t = t2.sqrt();
        let half = 0.5 * t;
        1.0 / t2 - half.cos() / (half.sin() * 2.0 * t)
    };
    let p = hat(phi);
    Matrix3::identity() - 0.5 * p + b * p * p
}
