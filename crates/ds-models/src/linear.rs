//! The linear DS x_dot = A (x - x*) of the paper's Sec. "Linear DS", for any Hurwitz A.

use crate::certificate::to_dynamic;
use crate::certificate::{check_hurwitz, max_real_eigenvalue};
use crate::{check_finite_matrix, DynamicalSystem, Error, Flow, FlowWindow, StabilityCertificate};
use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// x_dot = A (x - x*) with A Hurwitz (symmetric or not), flow
/// phi_tau(x) = x* + e^{A tau} (x - x*) (paper, Sec. "Linear DS").
#[derive(Clone, Debug, PartialEq)]
pub struct LinearDs<const N: usize> {
    a: SMatrix<f64, N, N>,
    /// ||A||_2, the largest singular value.
    norm: f64,
    /// sqrt(c2 / c1) of the certificate: ||e^{A s}|| <= this for s >= 0.
    condition: f64,
    attractor: SVector<f64, N>,
    certificate: StabilityCertificate<N>,
}

impl<const N: usize> LinearDs<N> {
    /// The linear DS with the certificate of A^T P + P A = -I.
    pub fn new(a: SMatrix<f64, N, N>, attractor: SVector<f64, N>) -> Result<Self, Error> {
        let certificate = StabilityCertificate::for_linear(&a, attractor, &SMatrix::identity())?;
        Ok(Self {
            a,
            norm: spectral_norm(&a),
            condition: condition(&certificate),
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
        check_hurwitz(&a, max_real_eigenvalue(&a))?;
        let distance = (certificate.attractor() - attractor).norm();
        if distance > 0.0 {
            return Err(Error::AttractorMismatch { distance });
        }
        certificate.check_linear(&a)?;
        Ok(Self {
            a,
            norm: spectral_norm(&a),
            condition: condition(&certificate),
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
    fn flow_and_sensitivity(
        &self,
        x: &SVector<f64, N>,
        tau: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let propagator = matrix_exponential(&(self.a * tau));
        (
            self.attractor + propagator * (x - self.attractor),
            propagator,
        )
    }
    /// With e = y - x* and 0 <= s <= w: f(phi_s y) = e^{A s} A e and d/ds f = e^{A s} A^2 e, and
    /// ||e^{A s}|| <= min(e^{||A|| s}, sqrt(c2 / c1)) (the second because V_L decreases along
    /// the flow), so speed <= ||A e|| g, acceleration <= ||A^2 e|| g and radius <= w speed with
    /// g that growth factor. A non-normal A has ||A^2 e|| far below ||A||^2 ||e||.
    fn window(&self, y: &SVector<f64, N>, width: f64) -> FlowWindow {
        let velocity = self.a * (y - self.attractor);
        let growth = crate::exp_upper_bound(self.norm * width).min(self.condition);
        let speed = velocity.norm() * growth;
        FlowWindow {
            radius: width * speed,
            speed,
            acceleration: (self.a * velocity).norm() * growth,
        }
    }
    fn time_scale(&self) -> f64 {
        1.0 / self.norm
    }
    /// One exponential e^{A step}, then e_{k+1} = e^{A step} e_k.
    fn sample_flow(
        &self,
        x: &SVector<f64, N>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &SVector<f64, N>) -> ControlFlow<()>,
    ) {
        let propagator = matrix_exponential(&(self.a * step));
        let mut e = x - self.attractor;
        for k in 0..count {
            if visit(k, &(self.attractor + e)).is_break() {
                return;
            }
            e = propagator * e;
        }
    }
}

/// sqrt(c2 / c1), or +infinity for a certificate without c2.
fn condition<const N: usize>(certificate: &StabilityCertificate<N>) -> f64 {
    certificate
        .c2()
        .map_or(f64::INFINITY, |c2| (c2 / certificate.c1()).sqrt())
}

/// ||A||_2 (construction time only: allocates).
fn spectral_norm<const N: usize>(a: &SMatrix<f64, N, N>) -> f64 {
    to_dynamic(a).singular_values().max()
}

/// e^M by scaling and squaring with a degree-18 Taylor polynomial (relative truncation error below
/// 1e-20 after scaling ||M|| to at most 1/2). Allocation-free for fixed-size matrices.
///
/// A matrix with a NaN or infinite entry (e.g. `LinearDs::flow(x, inf)`) gives a matrix of NaN at
/// once (docs/math.md, "Non-finite values"); a finite one needs at most about 1030 squarings.
pub fn matrix_exponential<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let norm = m.abs().row_sum().max(); // the infinity norm
    if !norm.is_finite() {
        return SMatrix::from_element(f64::NAN);
    }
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
