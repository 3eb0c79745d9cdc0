//! Jacobians for a DS written without one: a central finite difference of f (the default of
//! [`crate::DynamicalSystem::jacobian`]) and an exact forward-mode pass over [`Dual`] numbers for
//! a field written over [`Real`] (docs/math.md, "Jacobians of a new DS").

use crate::neural::{Dual, Real};
use nalgebra::{SMatrix, SVector};

/// The relative step of [`finite_difference_jacobian`]: eps^(1/3) with eps = 2^-52, the step that
/// balances the O(h^2) truncation error of a central difference against its O(eps / h) rounding.
pub const FINITE_DIFFERENCE_STEP: f64 = 6.055_454_452_393_343e-6;

/// J_f(x) by central differences: column k is (f(x + h_k e_k) - f(x - h_k e_k)) / (2 h_k) with
/// h_k = [`FINITE_DIFFERENCE_STEP`] max(1, |x_k|) (docs/math.md, "Jacobians of a new DS"). The
/// error is about h^2 ||f'''|| / 6 + eps ||f|| / h: near 1e-10 relative for a smooth f of unit
/// scale. 2N evaluations of f; no allocation. NaN where f is NaN.
pub fn finite_difference_jacobian<const N: usize>(
    velocity: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    x: &SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let mut jacobian = SMatrix::<f64, N, N>::zeros();
    for k in 0..N {
        let h = FINITE_DIFFERENCE_STEP * x[k].abs().max(1.0);
        let (mut plus, mut minus) = (*x, *x);
        plus[k] += h;
        minus[k] -= h;
        // The representable step, so that rounding of x_k +- h does not bias the quotient.
        let width = plus[k] - minus[k];
        let column = (velocity(&plus) - velocity(&minus)) / width;
        jacobian.set_column(k, &column);
    }
    jacobian
}

/// f(x) and the exact J_f(x) of a field written once over any [`Real`] scalar, by one
/// forward-mode pass with [`Dual`] numbers (each input carries its unit tangent). Write the field
/// generic, `fn field<R: Real>(x: &[R; N]) -> [R; N]`, and pass `|x| field(x)`; a function
/// g(x) the trait has no operator for is `x.chain(g(x.value()), g'(x.value()))`.
pub fn forward_jacobian<const N: usize>(
    field: impl Fn(&[Dual<N>; N]) -> [Dual<N>; N],
    x: &SVector<f64, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let values: [f64; N] = std::array::from_fn(|k| x[k]);
    let out = field(&Dual::variables(&values));
    let velocity = SVector::<f64, N>::from_fn(|i, _| out[i].value());
    let jacobian = SMatrix::<f64, N, N>::from_fn(|i, j| out[i].tangent[j]);
    (velocity, jacobian)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pendulum-like field written once over any scalar.
    fn field<R: Real>(x: &[R; 2]) -> [R; 2] {
        let sin = x[0].chain(x[0].value().sin(), x[0].value().cos());
        [x[1], -sin * 2.0 - x[1] * 0.5]
    }

    #[test]
    fn forward_and_finite_differences_agree_with_the_analytic_jacobian() {
        for (a, b) in [(0.3, -0.2), (2.5, 1.0), (-40.0, 7.0)] {
            let x = SVector::<f64, 2>::new(a, b);
            let analytic = SMatrix::<f64, 2, 2>::new(0.0, 1.0, -2.0 * a.cos(), -0.5);
            let (f, exact) = forward_jacobian(field, &x);
            assert_eq!(exact, analytic);
            assert_eq!(f, SVector::<f64, 2>::new(b, -2.0 * a.sin() - 0.5 * b));
            let fd = finite_difference_jacobian(
                |x: &SVector<f64, 2>| {
                    let y = field(&[x[0], x[1]]);
                    SVector::<f64, 2>::new(y[0], y[1])
                },
                &x,
            );
            assert!(
                (fd - analytic).amax() < 1e-8 * (1.0 + a.abs()),
                "{fd} vs {analytic}"
            );
        }
    }

    #[test]
    fn the_step_is_the_cube_root_of_epsilon() {
        assert!((FINITE_DIFFERENCE_STEP - f64::EPSILON.cbrt()).abs() < 1e-20);
    }
}
