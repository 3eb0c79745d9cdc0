//! The linear DS x_dot = A (x - x*) of the paper's Sec. "Linear DS", for any Hurwitz A.

use crate::certificate::max_real_eigenvalue;
use crate::{check_finite_matrix, DynamicalSystem, Error, Flow, StabilityCertificate};
use nalgebra::{SMatrix, SVector};

/// x_dot = A (x - x*) with A Hurwitz (symmetric or not), flow
/// phi_tau(x) = x* + e^{A tau} (x - x*) (paper, Sec. "Linear DS").
#[derive(Clone, Debug, PartialEq)]
pub struct LinearDs<const N: usize> {
    a: SMatrix<f64, N, N>,
    attractor: SVector<f64, N>,
    certificate: StabilityCertificate<N>,
}

impl<const N: usize> LinearDs<N> {
    /// The linear DS with the certificate of A^T P + P A = -I.
    pub fn new(a: SMatrix<f64, N, N>, attractor: SVector<f64, N>) -> Result<Self, Error> {
        let certificate = StabilityCertificate::for_linear(&a, attractor, &SMatrix::identity())?;
        Ok(Self {
            a,
            attractor,
            certificate,
        })
    }

    /// The linear DS with a given certificate, which is checked against A.
    pub fn with_certificate(
        a: SMatrix<f64, N, N>,
        attractor: SVector<f64, N>,
        certificate: StabilityCertificate<N>,
    ) -> Result<Self, Error> {
        check_finite_matrix("system matrix A", &a)?;
        check_finite_matrix("attractor", &attractor)?;
        let max_real_part = max_real_eigenvalue(&a);
        if max_real_part >= -1e-12 * a.amax().max(1.0) {
            return Err(Error::UnstableSystem { max_real_part });
        }
        let distance = (certificate.attractor() - attractor).norm();
        if distance > 0.0 {
            return Err(Error::AttractorMismatch { distance });
        }
        certificate.check_linear(&a)?;
        Ok(Self {
            a,
            attractor,
            certificate,
        })
    }

    /// A.
    pub fn system_matrix(&self) -> &SMatrix<f64, N, N> {
        &self.a
    }
}

impl<const N: usize> DynamicalSystem<N> for LinearDs<N> {
    #[inline]
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.a * (x - self.attractor)
    }
    #[inline]
    fn jacobian(&self, _x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.a
    }
    fn attractor(&self) -> &SVector<f64, N> {
        &self.attractor
    }
    fn certificate(&self) -> &StabilityCertificate<N> {
        &self.certificate
    }
}

impl<const N: usize> Flow<N> for LinearDs<N> {
    fn flow(&self, x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
        self.attractor + matrix_exponential(&(self.a * tau)) * (x - self.attractor)
    }
    fn sensitivity(&self, _x: &SVector<f64, N>, tau: f64) -> SMatrix<f64, N, N> {
        matrix_exponential(&(self.a * tau))
    }
    /// One exponential e^{A step}, then e_{k+1} = e^{A step} e_k.
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>),
    ) {
        let propagator = matrix_exponential(&(self.a * step));
        let mut e = x - self.attractor;
        for k in 0..count {
            visit(k, &(self.attractor + e));
            e = propagator * e;
        }
    }
}

/// e^M by scaling and squaring with a degree-18 Taylor polynomial (relative truncation error below
/// 1e-20 after scaling ||M|| to at most 1/2). Allocation-free for fixed-size matrices.
pub fn matrix_exponential<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let norm = m.abs().row_sum().max(); // the infinity norm
    let mut squarings = 0u32;
    let mut scale = 1.0;
    if norm > 0.5 {
        squarings = (norm / 0.5).log2().ceil() as u32;
        scale = 0.5f64.powi(squarings as i32);
    }
    let a = m * scale;
    // Horner: I + a (I + a/2 (I + a/3 (...)))
    let eye = SMatrix::<f64, N, N>::identity();
    let mut result = eye;
    for k in (1..=18).rev() {
        result = eye + (a * result) / k as f64;
    }
    for _ in 0..squarings {
        result = result * result;
    }
    result
}
