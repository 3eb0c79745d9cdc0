//! Gaussian mixture models: k-means++ initialisation, EM with full covariances, and selection of
//! the number of components by BIC. Deterministic for a seed.

use crate::error::{check_count, check_non_negative};
use crate::rng::SplitMix64;
use crate::Error;
use nalgebra::{Cholesky, SMatrix, SVector};

/// The most components a mixture may have ([`GmmSettings::max_components`], the K of
/// [`fit_gmm`]): a velocity evaluation of the LPV-DS costs O(K), and LASA shapes need at most 15.
pub const MAX_COMPONENTS: usize = 100;

/// The most EM iterations ([`GmmSettings::max_iterations`]), so that a zero tolerance still ends.
pub const MAX_EM_ITERATIONS: usize = 100_000;

/// Settings of [`fit_gmm`] and [`select_gmm`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct GmmSettings {
    /// Largest K tried by [`select_gmm`] (K = 1 ..= max_components), 1 to [`MAX_COMPONENTS`].
    pub max_components: usize,
    /// Seed of the k-means++ initialisation.
    pub seed: u64,
    /// EM iterations at most, 1 to [`MAX_EM_ITERATIONS`].
    pub max_iterations: usize,
    /// EM stops when the mean log-likelihood per sample changes by less than this (finite,
    /// >= 0).
    pub tolerance: f64,
    /// Added to every covariance's diagonal (squared data unit, finite, >= 0), keeping them
    /// definite.
    pub regularisation: f64,
}

/// Checks the settings against their documented ranges.
pub(crate) fn validate(settings: &GmmSettings) -> Result<(), Error> {
    check_count("max_components", settings.max_components, 1, MAX_COMPONENTS)?;
    check_count(
        "max_iterations",
        settings.max_iterations,
        1,
        MAX_EM_ITERATIONS,
    )?;
    check_non_negative("tolerance", settings.tolerance)?;
    check_non_negative("regularisation", settings.regularisation)
}

impl Default for GmmSettings {
    fn default() -> Self {
        Self {
            max_components: 10,
            seed: 1,
            max_iterations: 80,
            tolerance: 1e-5,
            regularisation: 1e-8,
        }
    }
}

impl GmmSettings {
    /// These settings with [`GmmSettings::max_components`] set to `max_components`.
    pub fn with_max_components(mut self, max_components: usize) -> Self {
        self.max_components = max_components;
        self
    }
    /// These settings with [`GmmSettings::seed`] set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// These settings with [`GmmSettings::max_iterations`] set to `max_iterations`.
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Self {
        self.max_iterations = max_iterations;
        self
    }
    /// These settings with [`GmmSettings::tolerance`] set to `tolerance`.
    pub fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }
    /// These settings with [`GmmSettings::regularisation`] set to `regularisation`.
    pub fn with_regularisation(mut self, regularisation: f64) -> Self {
        self.regularisation = regularisation;
        self
    }
}

/// A fitted mixture.
#[derive(Clone, Debug, PartialEq)]
pub struct Gmm<const D: usize> {
    /// pi_k.
    pub weights: Vec<f64>,
    /// mu_k.
    pub means: Vec<SVector<f64, D>>,
    /// Sigma_k.
    pub covariances: Vec<SMatrix<f64, D, D>>,
    /// Total log-likelihood of the data.
    pub log_likelihood: f64,
    /// The Bayesian information criterion -2 ln L + p ln n.
    pub bic: f64,
}

struct Prepared<const D: usize> {
    precision: Vec<SMatrix<f64, D, D>>,
    log_norm: Vec<f64>,
}

const LOG_2PI: f64 = 1.837_877_066_409_345_3;

fn prepare<const D: usize>(g: &Gmm<D>) -> Option<Prepared<D>> {
    let mut precision = Vec::with_capacity(g.weights.len());
    let mut log_norm = Vec::with_capacity(g.weights.len());
    for (w, s) in g.weights.iter().zip(&g.covariances) {
        let chol = Cholesky::new(*s)?;
        let log_det: f64 = 2.0 * (0..D).map(|i| chol.l_dirty()[(i, i)].ln()).sum::<f64>();
        precision.push(chol.inverse());
        log_norm.push(w.ln() - 0.5 * (log_det + D as f64 * LOG_2PI));
    }
    Some(Prepared {
        precision,
        log_norm,
    })
}

/// E-step: responsibilities into `resp` (n x K, row-major) and the log-likelihood.
fn expectation<const D: usize>(
    data: &[SVector<f64, D>],
    g: &Gmm<D>,
    p: &Prepared<D>,
    resp: &mut [f64],
) -> f64 {
    let k = g.weights.len();
    let mut total = 0.0;
    for (i, x) in data.iter().enumerate() {
        let row = &mut resp[i * k..(i + 1) * k];
        let mut max = f64::NEG_INFINITY;
        for j in 0..k {
            let d = x - g.means[j];
            row[j] = p.log_norm[j] - 0.5 * d.dot(&(p.precision[j] * d));
            max = max.max(row[j]);
        }
        let mut sum = 0.0;
        for r in row.iter_mut() {
            *r = (*r - max).exp();
            sum += *r;
        }
        for r in row.iter_mut() {
            *r /= sum;
        }
        total += max + sum.ln();
    }
    total
}

/// k-means++ seeding followed by a few Lloyd iterations; returns the centres.
fn kmeans_pp<const D: usize>(
    data: &[SVector<f64, D>],
    k: usize,
    rng: &mut SplitMix64,
) -> Vec<SVector<f64, D>> {
    let n = data.len();
    let mut centres = vec![data[(rng.next_u64() % n as u64) as usize]];
    let mut d2: Vec<f64> = data
        .iter()
        .map(|x| (x - centres[0]).norm_squared())
        .collect();
    while centres.len() < k {
        let total: f64 = d2.iter().sum();
        let mut target = rng.uniform() * total;
        let mut pick = n - 1;
        for (i, d) in d2.iter().enumerate() {
            target -= d;
            if target <= 0.0 {
                pick = i;
                break;
            }
        }
        centres.push(data[pick]);
        for (d, x) in d2.iter_mut().zip(data) {
            *d = d.min((x - data[pick]).norm_squared());
        }
    }
    let mut assign = vec![0usize; n];
    for _ in 0..20 {
        for (a, x) in assign.iter_mut().zip(data) {
            *a = (0..k)
                .min_by(|&i, &j| {
                    (x - centres[i])
                        .norm_squared()
                        .total_cmp(&(x - centres[j]).norm_squared())
                })
                .unwrap_or(0);
        }
        let mut sums = vec![SVector::<f64, D>::zeros(); k];
        let mut counts = vec![0usize; k];
        for (a, x) in assign.iter().zip(data) {
            sums[*a] += x;
            counts[*a] += 1;
        }
        for j in 0..k {
            if counts[j] > 0 {
                centres[j] = sums[j] / counts[j] as f64;
            }
        }
    }
    centres
}

fn check<const D: usize>(data: &[SVector<f64, D>], k: usize) -> Result<(), Error> {
    if let Some(index) = data.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
        return Err(Error::NonFiniteData {
            what: "GMM data point",
            index,
        });
    }
    // k <= MAX_COMPONENTS (checked by the caller), so this does not overflow.
    let needed = k * (D + 1) + 1;
    if data.len() < needed {
        return Err(Error::TooFewSamples {
            what: "GMM",
            needed,
            found: data.len(),
        });
    }
    Ok(())
}

/// Fits a K-component GMM by EM from a k-means++ start (K from 1 to [`MAX_COMPONENTS`]).
///
/// Data whose spread overflows f64 (or collapses it where `regularisation` is 0) make the
/// likelihood non-finite: that is [`Error::NotFinite`], never a mixture with NaN in it.
pub fn fit_gmm<const D: usize>(
    data: &[SVector<f64, D>],
    k: usize,
    settings: &GmmSettings,
) -> Result<Gmm<D>, Error> {
    validate(settings)?;
    check_count("number of components", k, 1, MAX_COMPONENTS)?;
    check(data, k)?;
    let n = data.len();
    let mut rng = SplitMix64::new(settings.seed.wrapping_add(k as u64));
    let centres = kmeans_pp(data, k, &mut rng);
    let mean = data.iter().sum::<SVector<f64, D>>() / n as f64;
    let spread = data
        .iter()
        .map(|x| (x - mean) * (x - mean).transpose())
        .sum::<SMatrix<f64, D, D>>()
        / n as f64;
    let reg = SMatrix::<f64, D, D>::identity() * settings.regularisation;
    let init_cov = spread / (k as f64).powf(2.0 / D as f64) + reg;
    let mut g = Gmm {
        weights: vec![1.0 / k as f64; k],
        means: centres,
        covariances: vec![init_cov; k],
        log_likelihood: f64::NEG_INFINITY,
        bic: f64::INFINITY,
    };
    let mut resp = vec![0.0; n * k];
    let mut previous = f64::NEG_INFINITY;
    for _ in 0..settings.max_iterations {
        let p = prepare(&g).ok_or(Error::NotFinite {
            what: "GMM covariance (lost definiteness)",
        })?;
        let ll = expectation(data, &g, &p, &mut resp);
        if !ll.is_finite() {
            return Err(Error::NotFinite {
                what: "GMM log-likelihood (the data's spread overflows f64, or a covariance collapsed)",
            });
        }
        g.log_likelihood = ll;
        if (ll - previous).abs() <= settings.tolerance * n as f64 {
            break;
        }
        previous = ll;
        // M-step.
        for j in 0..k {
            let nj: f64 = (0..n).map(|i| resp[i * k + j]).sum();
            if nj < 1e-9 * n as f64 {
                // An (almost) empty component keeps its previous parameters.
                continue;
            }
            let mu = (0..n)
                .map(|i| data[i] * resp[i * k + j])
                .sum::<SVector<f64, D>>()
                / nj;
            let cov = (0..n)
                .map(|i| (data[i] - mu) * (data[i] - mu).transpose() * resp[i * k + j])
                .sum::<SMatrix<f64, D, D>>()
                / nj;
            g.weights[j] = nj / n as f64;
            g.means[j] = mu;
            g.covariances[j] = 0.5 * (cov + cov.transpose()) + reg;
        }
        let total: f64 = g.weights.iter().sum();
        for w in &mut g.weights {
            *w /= total;
        }
    }
    let parameters = (k * (D + D * (D + 1) / 2) + k - 1) as f64;
    g.bic = -2.0 * g.log_likelihood + parameters * (n as f64).ln();
    let finite = g.weights.iter().all(|w| w.is_finite())
        && g.means.iter().all(|m| m.iter().all(|v| v.is_finite()))
        && g.covariances
            .iter()
            .all(|c| c.iter().all(|v| v.is_finite()))
        && g.bic.is_finite();
    if !finite {
        return Err(Error::NotFinite {
            what: "GMM parameters (the data's spread overflows f64)",
        });
    }
    Ok(g)
}

/// Fits K = 1, 2, ... up to max_components and keeps the lowest BIC, stopping early once the BIC
/// has risen for three K in a row; also returns (K, BIC) of each fit.
pub fn select_gmm<const D: usize>(
    data: &[SVector<f64, D>],
    settings: &GmmSettings,
) -> Result<(Gmm<D>, Vec<(usize, f64)>), Error> {
    validate(settings)?;
    let mut best: Option<Gmm<D>> = None;
    let mut scores = Vec::new();
    for k in 1..=settings.max_components {
        let g = match fit_gmm(data, k, settings) {
            Ok(g) => g,
            Err(Error::TooFewSamples { .. }) if best.is_some() => break,
            Err(e) => return Err(e),
        };
        scores.push((k, g.bic));
        if best.as_ref().is_none_or(|b| g.bic < b.bic) {
            best = Some(g);
        } else if scores.len() >= 4
            && scores[scores.len() - 4..]
                .windows(2)
                .all(|w| w[1].1 > w[0].1)
        {
            break;
        }
    }
    best.map(|b| (b, scores)).ok_or(Error::TooFewSamples {
        what: "GMM",
        needed: D + 2,
        found: data.len(),
    })
}
