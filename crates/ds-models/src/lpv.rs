//! The LPV-DS of the paper's Sec. "LPV-DS": a GMM-weighted mixture of linear systems.

use crate::certificate::symmetric_eigenvalues;
use crate::{check_finite_matrix, DynamicalSystem, Error, StabilityCertificate};
use nalgebra::{SMatrix, SVector};

/// The parameters of an LPV-DS, as learned (and as stored in model files: with the `serde`
/// feature these derive `Serialize`/`Deserialize`; the JSON schema is these field names with
/// vectors as arrays and matrices as arrays of rows).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LpvDsParameters<const N: usize> {
    /// pi_k: mixing weights of the GMM (positive, summing to 1).
    pub priors: Vec<f64>,
    /// mu_k: component means (state length unit).
    #[cfg_attr(feature = "serde", serde(with = "rows::vectors"))]
    pub means: Vec<SVector<f64, N>>,
    /// Sigma_k: component covariances (symmetric positive definite).
    #[cfg_attr(feature = "serde", serde(with = "rows::matrices"))]
    pub covariances: Vec<SMatrix<f64, N, N>>,
    /// A_k: the linear systems (1/s).
    #[cfg_attr(feature = "serde", serde(with = "rows::matrices"))]
    pub matrices: Vec<SMatrix<f64, N, N>>,
    /// x*: the attractor.
    #[cfg_attr(feature = "serde", serde(with = "rows::vector"))]
    pub attractor: SVector<f64, N>,
    /// P: the common Lyapunov matrix, A_k^T P + P A_k negative definite for every k.
    #[cfg_attr(feature = "serde", serde(with = "rows::matrix"))]
    pub lyapunov_matrix: SMatrix<f64, N, N>,
}

/// One Gaussian component, with what the posterior needs precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Component<const N: usize> {
    mean: SVector<f64, N>,
    precision: SMatrix<f64, N, N>,
    /// ln pi_k - 1/2 ln det Sigma_k (the common (2 pi)^{N/2} cancels in the posterior).
    log_weight: f64,
    matrix: SMatrix<f64, N, N>,
}

/// x_dot = sum_k gamma_k(x) A_k (x - x*), gamma_k the GMM posteriors (paper, Sec. "LPV-DS"), with
/// the certificate V_L = (x - x*)^T P (x - x*), alpha_L = min_k lambda_min(M_k) / lambda_max(P),
/// M_k = -(A_k^T P + P A_k), checked on construction (every M_k positive definite).
///
/// The posteriors are computed in log space, so they stay defined far from the data.
#[derive(Clone, Debug, PartialEq)]
pub struct LpvDs<const N: usize> {
    parameters: LpvDsParameters<N>,
    components: Vec<Component<N>>,
    /// The Gaussians by coordinate, for `velocity_and_jacobian` (up to 32 components).
    gaussians: Option<Box<Gaussians<N>>>,
    certificate: StabilityCertificate<N>,
}

/// The components' means, precisions and log-weights by coordinate (structure of arrays), so
/// that the first pass of `velocity_and_jacobian` over the components runs in SIMD lanes.
#[derive(Clone, Debug, PartialEq)]
struct Gaussians<const N: usize> {
    mean: [[f64; STACK_COMPONENTS]; N],
    precision: [[[f64; STACK_COMPONENTS]; N]; N],
    log_weight: [f64; STACK_COMPONENTS],
}

impl<const N: usize> Gaussians<N> {
    fn new(components: &[Component<N>]) -> Option<Box<Self>> {
        if components.len() > STACK_COMPONENTS {
            return None;
        }
        let mut g = Box::new(Self {
            mean: [[0.0; STACK_COMPONENTS]; N],
            precision: [[[0.0; STACK_COMPONENTS]; N]; N],
            log_weight: [f64::NEG_INFINITY; STACK_COMPONENTS],
        });
        for (i, c) in components.iter().enumerate() {
            g.log_weight[i] = c.log_weight;
            for r in 0..N {
                g.mean[r][i] = c.mean[r];
                for q in 0..N {
                    g.precision[r][q][i] = c.precision[(r, q)];
                }
            }
        }
        Some(g)
    }
}

impl<const N: usize> LpvDs<N> {
    /// Validates the parameters and derives the certificate.
    pub fn new(parameters: LpvDsParameters<N>) -> Result<Self, Error> {
        let k = parameters.priors.len();
        if k == 0
            || parameters.means.len() != k
            || parameters.covariances.len() != k
            || parameters.matrices.len() != k
        {
            return Err(Error::ComponentCount {
                priors: k,
                means: parameters.means.len(),
                covariances: parameters.covariances.len(),
                matrices: parameters.matrices.len(),
            });
        }
        check_finite_matrix("attractor", &parameters.attractor)?;
        for &p in &parameters.priors {
            crate::check_positive(&[("GMM prior", p)])?;
        }
        let total: f64 = parameters.priors.iter().sum();
        if (total - 1.0).abs() > 1e-6 {
            return Err(Error::PriorsNotNormalised { sum: total });
        }
        let mut components = Vec::with_capacity(k);
        for i in 0..k {
            check_finite_matrix("GMM mean", &parameters.means[i])?;
            check_finite_matrix("GMM covariance", &parameters.covariances[i])?;
            check_finite_matrix("LPV matrix A_k", &parameters.matrices[i])?;
            let s = &parameters.covariances[i];
            let asymmetry = (s - s.transpose()).amax();
            if asymmetry > 1e-9 * s.amax() {
                return Err(Error::NotSymmetric {
                    what: "GMM covariance",
                    asymmetry,
                });
            }
            let s = 0.5 * (s + s.transpose());
            let eig = symmetric_eigenvalues(&s);
            if eig.min() <= 0.0 {
                return Err(Error::NotPositiveDefinite {
                    what: "GMM covariance",
                    min_eigenvalue: eig.min(),
                });
            }
            let precision = s.try_inverse().ok_or(Error::NotPositiveDefinite {
                what: "GMM covariance",
                min_eigenvalue: eig.min(),
            })?;
            let log_det: f64 = eig.iter().map(|l| l.ln()).sum();
            components.push(Component {
                mean: parameters.means[i],
                precision,
                log_weight: parameters.priors[i].ln() - 0.5 * log_det,
                matrix: parameters.matrices[i],
            });
        }
        let p = parameters.lyapunov_matrix;
        // The certificate: M_k = -(A_k^T P + P A_k) must be positive definite for every k.
        // Validates P (finite, symmetric, positive definite) before it is used.
        StabilityCertificate::new(parameters.attractor, p, 1.0)?;
        let p_sym = 0.5 * (p + p.transpose());
        let c2 = symmetric_eigenvalues(&p_sym).max();
        let mut min_m = f64::INFINITY;
        for a in &parameters.matrices {
            let m = -(a.transpose() * p_sym + p_sym * a);
            min_m = min_m.min(symmetric_eigenvalues(&(0.5 * (m + m.transpose()))).min());
        }
        if min_m <= 0.0 {
            return Err(Error::CertificateViolated { worst: -min_m });
        }
        let certificate = StabilityCertificate::new(parameters.attractor, p, min_m / c2)?;
        Ok(Self {
            parameters,
            gaussians: Gaussians::new(&components),
            components,
            certificate,
        })
    }

    /// The parameters.
    pub fn parameters(&self) -> &LpvDsParameters<N> {
        &self.parameters
    }

    /// K, the number of components.
    pub fn components(&self) -> usize {
        self.components.len()
    }

    /// ln(pi_k N_k(x)) of component k (up to the common constant): NaN where the quadratic form
    /// overflows to inf - inf (||x|| ~ 1e150), a component whose weight is then taken as 0, as
    /// every pass over the components does (`velocity`, `jacobian`, `velocity_and_jacobian`,
    /// `posteriors`).
    #[inline]
    fn log_term(c: &Component<N>, x: &SVector<f64, N>) -> f64 {
        let d = x - c.mean;
        c.log_weight - 0.5 * d.dot(&(c.precision * d))
    }

    /// The largest log-weight ln(pi_k N_k(x)) (up to the common constant), for the log-sum-exp;
    /// NaN log-terms dropped (-inf if every one is NaN or -inf).
    #[inline]
    fn log_terms_max(&self, x: &SVector<f64, N>) -> f64 {
        self.components
            .iter()
            .map(|c| Self::log_term(c, x))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// gamma_k(x) for every component, written into `out`, which must have length K
    /// ([`Error::LengthMismatch`] otherwise). Far from every component, where each Gaussian
    /// underflows, the posterior is the limit: all weight on the dominant component. A
    /// non-finite x gives NaN posteriors.
    pub fn posteriors(&self, x: &SVector<f64, N>, out: &mut [f64]) -> Result<(), Error> {
        if out.len() != self.components.len() {
            return Err(Error::LengthMismatch {
                what: "posterior output slice",
                expected: self.components.len(),
                found: out.len(),
            });
        }
        let max = self.log_terms_max(x);
        if !max.is_finite() {
            let dominant = self.dominant(x);
            for (k, o) in out.iter_mut().enumerate() {
                *o = match dominant {
                    Some(d) => f64::from(u8::from(d == k)),
                    None => f64::NAN,
                };
            }
            return Ok(());
        }
        let mut sum = 0.0;
        for (o, c) in out.iter_mut().zip(&self.components) {
            *o = weight(Self::log_term(c, x), max);
            sum += *o;
        }
        for o in out.iter_mut() {
            *o /= sum;
        }
        Ok(())
    }

    /// The component that carries all the posterior weight in the limit far from the data, used
    /// where every log-term ln(pi_k N_k(x)) overflows to -inf (e.g. at ||x|| ~ 1e155): the smallest
    /// Mahalanobis form (x - mu_k)^T Sigma_k^-1 (x - mu_k), compared after scaling x and the means
    /// by a common factor so that nothing overflows (ties: the larger log-weight). `None` for a
    /// non-finite x.
    fn dominant(&self, x: &SVector<f64, N>) -> Option<usize> {
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        let scale = self
            .components
            .iter()
            .map(|c| c.mean.amax())
            .fold(x.amax(), f64::max)
            .max(f64::MIN_POSITIVE);
        let mut best: Option<(usize, f64, f64)> = None;
        for (k, c) in self.components.iter().enumerate() {
            let d = x / scale - c.mean / scale;
            let form = d.dot(&(c.precision * d));
            let better = match best {
                None => true,
                Some((_, f, w)) => form < f || (form == f && c.log_weight > w),
            };
            if better {
                best = Some((k, form, c.log_weight));
            }
        }
        best.map(|(k, _, _)| k)
    }

    /// f and J_f where every Gaussian underflows: the dominant component alone (its posterior
    /// is 1 and locally constant), or NaN for a non-finite x.
    fn far_field(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        match self.dominant(x) {
            Some(k) => {
                let a = self.components[k].matrix;
                (a * (x - self.parameters.attractor), a)
            }
            None => (
                SVector::from_element(f64::NAN),
                SMatrix::from_element(f64::NAN),
            ),
        }
    }
}

impl<const N: usize> DynamicalSystem<N> for LpvDs<N> {
    /// One pass over the components on the stack (up to 32; beyond, two passes); components below
    /// e^-40 of the largest are skipped.
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let e = x - self.parameters.attractor;
        let k = self.components.len();
        let mut v = SVector::<f64, N>::zeros();
        let mut sum = 0.0;
        if k > STACK_COMPONENTS {
            let max = self.log_terms_max(x);
            if !max.is_finite() {
                return self.far_field(x).0;
            }
            for c in &self.components {
                let w = weight(Self::log_term(c, x), max);
                if w > 0.0 {
                    sum += w;
                    v += w * (c.matrix * e);
                }
            }
            return v / sum;
        }
        let mut log = [0.0; STACK_COMPONENTS];
        let mut max = f64::NEG_INFINITY;
        for (i, c) in self.components.iter().enumerate() {
            let d = x - c.mean;
            log[i] = c.log_weight - 0.5 * d.dot(&(c.precision * d));
            max = max.max(log[i]);
        }
        if !max.is_finite() {
            return self.far_field(x).0;
        }
        for (i, c) in self.components.iter().enumerate() {
            let d = log[i] - max;
            if d >= -40.0 {
                let w = d.exp();
                sum += w;
                v += w * (c.matrix * e);
            }
        }
        v / sum
    }

    /// J = sum_k gamma_k A_k + sum_k (A_k e) (grad gamma_k)^T with
    /// grad gamma_k = gamma_k (g_k - sum_j gamma_j g_j), g_k = -Sigma_k^-1 (x - mu_k), computed as
    /// `velocity_and_jacobian` does, with g_k centred on a component of the largest weight, but
    /// over every component whose weight does not underflow (docs/math.md, "LPV-DS Jacobian").
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let e = x - self.parameters.attractor;
        // The largest log-term and its component (NaN never compares larger).
        let mut max = f64::NEG_INFINITY;
        let mut star = None;
        for (i, c) in self.components.iter().enumerate() {
            let l = Self::log_term(c, x);
            if l > max {
                max = l;
                star = Some(i);
            }
        }
        let Some(star) = star.filter(|_| max.is_finite()) else {
            return self.far_field(x).1;
        };
        let c_star = &self.components[star];
        let g_star = -(c_star.precision * (x - c_star.mean));
        let mut sums = CentredSums::default();
        for c in &self.components {
            let w = weight(Self::log_term(c, x), max);
            if w > 0.0 {
                sums.add(w, &c.matrix, &e, -(c.precision * (x - c.mean)) - g_star);
            }
        }
        sums.finish().1
    }

    fn attractor(&self) -> &SVector<f64, N> {
        &self.parameters.attractor
    }

    fn certificate(&self) -> &StabilityCertificate<N> {
        &self.certificate
    }

    /// The Gaussians evaluated once for both, on the stack for up to 32 components (beyond,
    /// `velocity` and `jacobian`): the log-weights and g_k of every component in SIMD lanes over
    /// the components by coordinate, then one weighted pass over those within e^-40 of the
    /// largest.
    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let Some(gaussians) = self.gaussians.as_deref() else {
            return (self.velocity(x), self.jacobian(x));
        };
        let k = self.components.len().min(STACK_COMPONENTS);
        let e = x - self.parameters.attractor;
        // g_k = -Sigma_k^-1 (x - mu_k) and the log-weights ln pi_k N_k(x) (up to a common
        // constant), component by component in SIMD lanes (the entries past K stay -inf).
        let mut log = [f64::NEG_INFINITY; STACK_COMPONENTS];
        let mut grad = [[0.0; STACK_COMPONENTS]; N];
        for i in 0..k {
            let d: [f64; N] = std::array::from_fn(|r| x[r] - gaussians.mean[r][i]);
            let mut quadratic = 0.0;
            for r in 0..N {
                let mut gr = 0.0;
                for (q, dq) in d.iter().enumerate() {
                    gr -= gaussians.precision[r][q][i] * dq;
                }
                grad[r][i] = gr;
                quadratic += d[r] * gr;
            }
            log[i] = gaussians.log_weight[i] + 0.5 * quadratic;
        }
        // The largest, NaN dropped, in two lanes (the entries past K are -inf).
        let mut lanes = [f64::NEG_INFINITY; 2];
        for pair in 0..k.div_ceil(2).min(STACK_COMPONENTS / 2) {
            for (lane, value) in lanes.iter_mut().enumerate() {
                *value = value.max(log[2 * pair + lane]);
            }
        }
        let max = lanes[0].max(lanes[1]);
        if !max.is_finite() {
            return self.far_field(x);
        }
        // One pass over the weights w_k = e^(log_k - max), with g_k centred on g_* of a component
        // of the largest weight: S = sum w_k, sum w_k A_k e, G = sum w_k (g_k - g_*) and
        // sum w_k (A_k + (A_k e) (g_k - g_*)^T); then f = (sum w A e) / S and
        // J = (sum w (A + A e (g - g_*)^T)) / S - f (G / S)^T, which is `jacobian`'s
        // sum gamma A + sum (A e) (gamma (g - sum gamma g))^T: the g_* terms cancel exactly in
        // the algebra. Centred, a dominant component adds exactly w A (its g - g_* is 0), so A is
        // never absorbed into a large A e g^T and subtracted back out, as it would be far from
        // the data or along a thin covariance (docs/math.md, "LPV-DS Jacobian").
        let star = log[..k].iter().position(|&l| l == max).unwrap_or(0);
        let g_star = SVector::<f64, N>::from_fn(|r, _| grad[r][star]);
        let mut sums = CentredSums::default();
        for (i, c) in self.components.iter().enumerate() {
            // Below e^-40 of the largest a component changes f by less than K e^-40 (1e-16)
            // relative: skip its exponential, most of the cost. J it changes by up to about
            // e^-40 (M / m) (1 + 2 ||e|| ||g_k - g_*||) relative (M, m the largest and smallest
            // ||A_k||): 1e-15 near the data, but growing as |e|^2 far from it (docs/math.md,
            // "LPV-DS Jacobian"). A NaN log-weight (an overflow far from the data) is skipped
            // too, as in `velocity`.
            let d = log[i] - max;
            if d < -40.0 || d.is_nan() {
                continue;
            }
            let gi = SVector::<f64, N>::from_fn(|r, _| grad[r][i]) - g_star;
            sums.add(d.exp(), &c.matrix, &e, gi);
        }
        sums.finish()
    }
}

/// The four weighted sums of the centred one-pass f and J_f (docs/math.md, "LPV-DS Jacobian"):
/// S = sum w_k, sum w_k A_k e, G = sum w_k (g_k - g_*) and sum w_k (A_k + (A_k e)(g_k - g_*)^T).
struct CentredSums<const N: usize> {
    sum: f64,
    velocity: SVector<f64, N>,
    gradient: SVector<f64, N>,
    jacobian: SMatrix<f64, N, N>,
}

impl<const N: usize> Default for CentredSums<N> {
    fn default() -> Self {
        Self {
            sum: 0.0,
            velocity: SVector::zeros(),
            gradient: SVector::zeros(),
            jacobian: SMatrix::zeros(),
        }
    }
}

impl<const N: usize> CentredSums<N> {
    /// Adds component k: weight w > 0, its A_k, e = x - x* and g_k - g_*.
    #[inline]
    fn add(&mut self, w: f64, a: &SMatrix<f64, N, N>, e: &SVector<f64, N>, g: SVector<f64, N>) {
        let ae = a * e;
        self.sum += w;
        self.velocity += w * ae;
        self.gradient += w * g;
        self.jacobian += w * a + (w * ae) * g.transpose();
    }

    /// f = (sum w A e) / S and J = (sum w (A + A e (g - g_*)^T)) / S - f (G / S)^T.
    #[inline]
    fn finish(self) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let f = self.velocity / self.sum;
        (
            f,
            self.jacobian / self.sum - f * (self.gradient / self.sum).transpose(),
        )
    }
}

/// e^(log - max), the unnormalised weight of a component of log-term `log`: 0 for a NaN log-term
/// (see `LpvDs::log_term`).
#[inline]
fn weight(log: f64, max: f64) -> f64 {
    let d = log - max;
    if d.is_nan() {
        0.0
    } else {
        d.exp()
    }
}

/// Components handled on the stack by `velocity_and_jacobian`.
const STACK_COMPONENTS: usize = 32;

#[cfg(feature = "serde")]
mod rows {
    //! Vectors as JSON arrays and matrices as arrays of rows.
    use nalgebra::{SMatrix, SVector};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    fn to_rows<const N: usize>(m: &SMatrix<f64, N, N>) -> Vec<Vec<f64>> {
        (0..N)
            .map(|i| (0..N).map(|j| m[(i, j)]).collect())
            .collect()
    }

    fn from_rows<const N: usize, E: serde::de::Error>(
        r: Vec<Vec<f64>>,
    ) -> Result<SMatrix<f64, N, N>, E> {
        if r.len() != N || r.iter().any(|row| row.len() != N) {
            return Err(E::custom(format!("expected a {N}x{N} matrix")));
        }
        Ok(SMatrix::from_fn(|i, j| r[i][j]))
    }

    fn from_vec<const N: usize, E: serde::de::Error>(v: Vec<f64>) -> Result<SVector<f64, N>, E> {
        if v.len() != N {
            return Err(E::custom(format!(
                "expected a vector of {N} numbers, found {}",
                v.len()
            )));
        }
        Ok(SVector::from_fn(|i, _| v[i]))
    }

    pub mod vector {
        use super::*;
        pub fn serialize<S: Serializer, const N: usize>(
            v: &SVector<f64, N>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.iter().copied().collect::<Vec<_>>().serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
            d: D,
        ) -> Result<SVector<f64, N>, D::Error> {
            from_vec(Vec::<f64>::deserialize(d)?)
        }
    }

    pub mod matrix {
        use super::*;
        pub fn serialize<S: Serializer, const N: usize>(
            m: &SMatrix<f64, N, N>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            to_rows(m).serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
            d: D,
        ) -> Result<SMatrix<f64, N, N>, D::Error> {
            from_rows(Vec::<Vec<f64>>::deserialize(d)?)
        }
    }

    pub mod vectors {
        use super::*;
        pub fn serialize<S: Serializer, const N: usize>(
            v: &[SVector<f64, N>],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.iter()
                .map(|x| x.iter().copied().collect::<Vec<_>>())
                .collect::<Vec<_>>()
                .serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
            d: D,
        ) -> Result<Vec<SVector<f64, N>>, D::Error> {
            Vec::<Vec<f64>>::deserialize(d)?
                .into_iter()
                .map(from_vec)
                .collect()
        }
    }

    pub mod matrices {
        use super::*;
        pub fn serialize<S: Serializer, const N: usize>(
            v: &[SMatrix<f64, N, N>],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.iter().map(to_rows).collect::<Vec<_>>().serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
            d: D,
        ) -> Result<Vec<SMatrix<f64, N, N>>, D::Error> {
            Vec::<Vec<Vec<f64>>>::deserialize(d)?
                .into_iter()
                .map(from_rows)
                .collect()
        }
    }
}
