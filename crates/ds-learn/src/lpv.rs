//! Learning a certified LPV-DS from demonstrations (paper, Sec. "LPV-DS"; Figueroa and Billard's
//! construction): GMM clustering, then the P-step (a Lyapunov matrix from the data), then the
//! A-step (least squares on the velocities subject to A_k^T P + P A_k <= -eps I). The joint
//! problem is bilinear in (P, A_k); it is solved in this order, once: P first from the
//! demonstrations, then the A_k given P. The state has any dimension N from 1 to
//! [`MAX_DIMENSION`] (a const generic): 2-D LMIs are second-order cones, N >= 3 needs the `sdp`
//! feature (PSD cones; `crate::stability`).

use crate::error::{check_count, check_positive};
use crate::gmm::{select_gmm, Gmm, GmmSettings};
use crate::stability::{lyapunov_from_data, matrices_from_data};
use crate::Error;
use ds_models::{LpvDs, LpvDsParameters};
use nalgebra::{SMatrix, SVector};

/// One demonstration in N dimensions (2 unless given): positions (m) and velocities (m/s), same
/// length.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<const N: usize = 2> {
    /// Positions.
    pub positions: Vec<SVector<f64, N>>,
    /// Velocities.
    pub velocities: Vec<SVector<f64, N>>,
}

impl<const N: usize> Trajectory<N> {
    /// A demonstration recorded as positions only, at a fixed sample period `dt` (s): velocities
    /// by central differences, a forward difference at the first sample and zero at the last
    /// (the demonstration ends at rest on the attractor).
    pub fn from_positions(positions: Vec<SVector<f64, N>>, dt: f64) -> Self {
        let n = positions.len();
        let x = &positions;
        let velocities = (0..n)
            .map(|i| match i {
                i if i + 1 == n => SVector::zeros(),
                0 => (x[1] - x[0]) / dt,
                i => (x[i + 1] - x[i - 1]) / (2.0 * dt),
            })
            .collect();
        Self {
            positions,
            velocities,
        }
    }
}

/// The largest state dimension [`fit_lpvds`] learns (the clustering's position-direction
/// features have 2N entries, written out for N = 1 to 6; a task-space position is 3-D).
pub const MAX_DIMENSION: usize = 6;

/// The check every consumer of demonstrations shares: positions and velocities of equal length
/// ([`Error::LengthMismatch`]) and every sample finite, also those a stride skips
/// ([`Error::NonFiniteSample`], naming the demonstration and the sample).
pub(crate) fn check_demonstrations<const N: usize>(
    demonstrations: &[Trajectory<N>],
) -> Result<(), Error> {
    for (k, d) in demonstrations.iter().enumerate() {
        if d.positions.len() != d.velocities.len() {
            return Err(Error::LengthMismatch {
                demonstration: k,
                positions: d.positions.len(),
                velocities: d.velocities.len(),
            });
        }
        for (quantity, values) in [("position", &d.positions), ("velocity", &d.velocities)] {
            if let Some(i) = values.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
                return Err(Error::NonFiniteSample {
                    demonstration: k,
                    sample: i,
                    quantity,
                    value: values[i].iter().copied().collect(),
                });
            }
        }
    }
    Ok(())
}

/// The most candidate clusterings [`ClusterFeatures::BestDirectionWeight`] may list (each is a
/// full fit on its own thread).
pub const MAX_CANDIDATES: usize = 8;

/// What the GMM clusters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ClusterFeatures {
    /// Positions only.
    Position,
    /// Positions and velocity directions scaled by `weight` times the positions' standard
    /// deviation (as the reference implementation does), so that segments of the path that pass
    /// near each other in different directions get different components. The posteriors of the
    /// learned DS use the position marginal.
    PositionAndDirection {
        /// Relative weight of the direction (finite, > 0; for none use
        /// [`ClusterFeatures::Position`]).
        weight: f64,
    },
    /// [`ClusterFeatures::PositionAndDirection`] with each of these weights (1 to
    /// [`MAX_CANDIDATES`] of them); the model with the lowest mean velocity error on the data (the
    /// A-step's own objective) is kept.
    BestDirectionWeight(&'static [f64]),
}

/// Settings of [`fit_lpvds`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LpvSettings {
    /// GMM fitting and model selection (K by BIC).
    pub gmm: GmmSettings,
    /// What is clustered (default: the better of the direction weights 0.5 and 1.5).
    pub features: ClusterFeatures,
    /// P >= lyapunov_margin I in the P-step (with trace P = 1): in (0, 0.5).
    pub lyapunov_margin: f64,
    /// A_k^T P + P A_k <= -stability_margin I in the A-step (1/s with trace P = 1; finite, > 0);
    /// it lower-bounds the certified rate alpha_L.
    pub stability_margin: f64,
    /// Keep every `stride`-th sample for the regression (1 = all; at least 1).
    pub stride: usize,
    /// Keep every `cluster_stride`-th of those for the GMM and the P-step (both need far fewer
    /// points than the regression, and they are most of the learning time; at least 1).
    pub cluster_stride: usize,
    /// The convergence check on the demonstrations (dimensionless, in [0, 1)): each must end
    /// within `convergence_tolerance` times its largest distance to the attractor, or the fit is
    /// refused with [`Error::NotConvergent`]. A learned DS converges to the attractor from every
    /// start, so a demonstration that ends far from it (one that moves away from it, or an
    /// attractor given in the wrong place or unit) cannot be reproduced by any certified model.
    pub convergence_tolerance: f64,
}

impl Default for LpvSettings {
    fn default() -> Self {
        Self {
            gmm: GmmSettings {
                max_components: 15,
                ..GmmSettings::default()
            },
            features: ClusterFeatures::BestDirectionWeight(&[0.5, 1.5]),
            lyapunov_margin: 1e-2,
            stability_margin: 0.03,
            stride: 1,
            cluster_stride: 4,
            convergence_tolerance: 0.05,
        }
    }
}

impl LpvSettings {
    /// These settings with [`LpvSettings::gmm`] set to `gmm`.
    pub fn with_gmm(mut self, gmm: GmmSettings) -> Self {
        self.gmm = gmm;
        self
    }
    /// These settings with [`LpvSettings::features`] set to `features`.
    pub fn with_features(mut self, features: ClusterFeatures) -> Self {
        self.features = features;
        self
    }
    /// These settings with [`LpvSettings::lyapunov_margin`] set to `lyapunov_margin`.
    pub fn with_lyapunov_margin(mut self, lyapunov_margin: f64) -> Self {
        self.lyapunov_margin = lyapunov_margin;
        self
    }
    /// These settings with [`LpvSettings::stability_margin`] set to `stability_margin`.
    pub fn with_stability_margin(mut self, stability_margin: f64) -> Self {
        self.stability_margin = stability_margin;
        self
    }
    /// These settings with [`LpvSettings::stride`] set to `stride`.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }
    /// These settings with [`LpvSettings::cluster_stride`] set to `cluster_stride`.
    pub fn with_cluster_stride(mut self, cluster_stride: usize) -> Self {
        self.cluster_stride = cluster_stride;
        self
    }
    /// These settings with [`LpvSettings::convergence_tolerance`] set to `convergence_tolerance`.
    pub fn with_convergence_tolerance(mut self, convergence_tolerance: f64) -> Self {
        self.convergence_tolerance = convergence_tolerance;
        self
    }
}

/// A learned, certified LPV-DS (N-D, 2 unless given).
#[derive(Clone, Debug)]
pub struct LpvFit<const N: usize = 2> {
    /// The model (its certificate was checked on construction).
    pub ds: LpvDs<N>,
    /// BIC of every K tried.
    pub bic: Vec<(usize, f64)>,
    /// Samples used.
    pub samples: usize,
}

/// The stages [`fit_lpvds`] reports through its progress callback.
#[derive(Clone, Debug, PartialEq)]
pub enum Stage {
    /// Clustering with the chosen K.
    Clustered {
        /// K.
        components: usize,
    },
    /// The Lyapunov matrix P is known.
    Lyapunov,
    /// The A_k are known and the model is certified.
    Certified {
        /// alpha_L.
        decay_rate: f64,
    },
}

/// Learns an LPV-DS converging to `attractor` (paper, Sec. "LPV-DS"), in N dimensions (1 to
/// [`MAX_DIMENSION`]; N >= 3 needs the `sdp` feature, else [`Error::UnsupportedDimension`]).
///
/// The demonstrations are checked first: equal lengths and finite samples (naming the
/// demonstration and sample), and consistency with convergence to the attractor (each ends within
/// [`LpvSettings::convergence_tolerance`] times its largest distance to it, else
/// [`Error::NotConvergent`]). Then the final sample of each demonstration (LASA's zero-velocity
/// end point) is dropped for clustering and regression alike, and so is every other sample with
/// zero velocity, whose direction is undefined (docs/math.md, "LPV-DS learning").
pub fn fit_lpvds<const N: usize>(
    demonstrations: &[Trajectory<N>],
    attractor: SVector<f64, N>,
    settings: &LpvSettings,
    progress: &mut dyn FnMut(Stage),
) -> Result<LpvFit<N>, Error> {
    if N == 0 || N > MAX_DIMENSION || (N >= 3 && !cfg!(feature = "sdp")) {
        return Err(Error::UnsupportedDimension { found: N });
    }
    let candidates = validate(settings)?;
    if !attractor.iter().all(|c| c.is_finite()) {
        return Err(Error::NotFinite { what: "attractor" });
    }
    check_demonstrations(demonstrations)?;
    for (k, d) in demonstrations.iter().enumerate() {
        let Some(last) = d.positions.last() else {
            continue;
        };
        let largest = d
            .positions
            .iter()
            .map(|p| (p - attractor).norm())
            .fold(0.0, f64::max);
        let end = (last - attractor).norm();
        if end > settings.convergence_tolerance * largest {
            return Err(Error::NotConvergent {
                demonstration: k,
                end_distance: end,
                largest_distance: largest,
                tolerance: settings.convergence_tolerance,
            });
        }
    }
    let mut x = Vec::new();
    let mut v = Vec::new();
    for d in demonstrations {
        let n = d.positions.len().saturating_sub(1); // drop the final zero-velocity sample
        for i in (0..n).step_by(settings.stride) {
            if d.velocities[i].norm() > 0.0 {
                x.push(d.positions[i]);
                v.push(d.velocities[i]);
            }
        }
    }
    if x.len() < 20 {
        return Err(Error::TooFewSamples {
            what: "LPV-DS",
            needed: 20,
            found: x.len(),
        });
    }
    let xs: Vec<SVector<f64, N>> = x.iter().step_by(settings.cluster_stride).copied().collect();
    let vs: Vec<SVector<f64, N>> = v.iter().step_by(settings.cluster_stride).copied().collect();
    let errors: Vec<SVector<f64, N>> = x.iter().map(|p| p - attractor).collect();
    // The P-step has one slack per sample: the clustering subset suffices.
    let subset_errors: Vec<SVector<f64, N>> = xs.iter().map(|p| p - attractor).collect();
    let p = lyapunov_from_data(&subset_errors, &vs, settings.lyapunov_margin)?;
    progress(Stage::Lyapunov);
    // The candidate clusterings are independent: fit them on scoped threads (one per candidate)
    // and pick in candidate order, so the result does not depend on scheduling.
    let fits: Vec<Result<CandidateFit<N>, Error>> = std::thread::scope(|scope| {
        let handles: Vec<_> = candidates
            .iter()
            .map(|&direction_weight| {
                let (xs, vs, x, v, errors, p) = (&xs, &vs, &x, &v, &errors, &p);
                scope.spawn(move || {
                    let (gmm, bic) = cluster(xs, vs, direction_weight, &settings.gmm)?;
                    let k = gmm.weights.len();
                    let ds = regress(gmm, x, v, errors, attractor, p, settings.stability_margin)?;
                    Ok((ds, bic, k))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or(Err(Error::InvalidSetting {
                    what: "fit thread",
                    reason: "panicked",
                }))
            })
            .collect()
    });
    let mut best: Option<(f64, LpvFit<N>)> = None;
    for fit in fits {
        let (ds, bic, k) = fit?;
        progress(Stage::Clustered { components: k });
        let error = x
            .iter()
            .zip(&v)
            .map(|(xi, vi)| (ds_models::DynamicalSystem::velocity(&ds, xi) - vi).norm())
            .sum::<f64>()
            / x.len() as f64;
        if best.as_ref().is_none_or(|(e, _)| error < *e) {
            best = Some((
                error,
                LpvFit {
                    ds,
                    bic,
                    samples: x.len(),
                },
            ));
        }
    }
    let (_, fit) = best.ok_or(Error::InvalidSetting {
        what: "features",
        reason: "no candidate",
    })?;
    progress(Stage::Certified {
        decay_rate: ds_models::DynamicalSystem::certificate(&fit.ds).decay_rate(),
    });
    Ok(fit)
}

/// Checks the settings against their documented ranges; returns the candidate direction weights
/// (None: positions only).
fn validate(settings: &LpvSettings) -> Result<Vec<Option<f64>>, Error> {
    for (what, stride) in [
        ("stride", settings.stride),
        ("cluster_stride", settings.cluster_stride),
    ] {
        check_count(what, stride, 1, usize::MAX)?;
    }
    check_positive("stability_margin", settings.stability_margin)?;
    let m = settings.lyapunov_margin;
    if !(m > 0.0 && m < 0.5) {
        return Err(Error::OutOfRange {
            what: "lyapunov_margin",
            value: m,
            expected: "in (0, 0.5)",
        });
    }
    let t = settings.convergence_tolerance;
    if !(0.0..1.0).contains(&t) {
        return Err(Error::OutOfRange {
            what: "convergence_tolerance",
            value: t,
            expected: "in [0, 1)",
        });
    }
    crate::gmm::validate(&settings.gmm)?;
    let candidates: Vec<Option<f64>> = match settings.features {
        ClusterFeatures::Position => vec![None],
        ClusterFeatures::PositionAndDirection { weight } => vec![Some(weight)],
        ClusterFeatures::BestDirectionWeight(weights) => {
            check_count("direction weights", weights.len(), 1, MAX_CANDIDATES)?;
            weights.iter().copied().map(Some).collect()
        }
    };
    for w in candidates.iter().flatten() {
        check_positive("direction weight", *w)?;
    }
    Ok(candidates)
}

/// A candidate's model, its BIC scores and K.
type CandidateFit<const N: usize> = (LpvDs<N>, Vec<(usize, f64)>, usize);

/// The A-step for a clustering, and the certification of the result.
fn regress<const N: usize>(
    gmm: Gmm<N>,
    x: &[SVector<f64, N>],
    v: &[SVector<f64, N>],
    errors: &[SVector<f64, N>],
    attractor: SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    margin: f64,
) -> Result<LpvDs<N>, Error> {
    // Posteriors of the position GMM at every sample, then Phi^T Phi and Phi^T y.
    let probe = LpvDs::new(LpvDsParameters {
        priors: gmm.weights.clone(),
        means: gmm.means.clone(),
        covariances: gmm.covariances.clone(),
        matrices: vec![-SMatrix::identity(); gmm.weights.len()],
        attractor,
        lyapunov_matrix: SMatrix::identity(),
    })
    .map_err(Error::Uncertified)?;
    let k = gmm.weights.len();
    let mut gamma = vec![0.0; k];
    let (rows, block) = (N * x.len(), N * N);
    let mut phi = faer::Mat::<f64>::zeros(rows, block * k);
    let mut y = faer::Mat::<f64>::zeros(rows, 1);
    for (i, (xi, vi)) in x.iter().zip(v).enumerate() {
        probe
            .posteriors(xi, &mut gamma)
            .map_err(Error::Uncertified)?;
        let e = errors[i];
        for (c, g) in gamma.iter().enumerate() {
            // (A e)_r = sum_s a_rs e_s, with a_rs at column N^2 c + N r + s (A row-major).
            for r in 0..N {
                for (s, es) in e.iter().enumerate() {
                    phi[(N * i + r, block * c + N * r + s)] = g * es;
                }
            }
        }
        for r in 0..N {
            y[(N * i + r, 0)] = vi[r];
        }
    }
    let gram_m = phi.transpose() * &phi;
    let cross_m = phi.transpose() * &y;
    let gram: Vec<Vec<f64>> = (0..block * k)
        .map(|i| (0..block * k).map(|j| gram_m[(i, j)]).collect())
        .collect();
    let cross: Vec<f64> = (0..block * k).map(|i| cross_m[(i, 0)]).collect();
    let matrices = matrices_from_data(&gram, &cross, p, margin)?;
    // Never return an uncertified model: LpvDs::new checks every M_k.
    LpvDs::new(LpvDsParameters {
        priors: gmm.weights,
        means: gmm.means,
        covariances: gmm.covariances,
        matrices,
        attractor,
        lyapunov_matrix: *p,
    })
    .map_err(Error::Uncertified)
}

/// The GMM on positions (directly, or as the position marginal of a position-direction GMM).
fn cluster<const N: usize>(
    x: &[SVector<f64, N>],
    v: &[SVector<f64, N>],
    direction_weight: Option<f64>,
    settings: &GmmSettings,
) -> Result<(Gmm<N>, Vec<(usize, f64)>), Error> {
    let Some(weight) = direction_weight else {
        return select_gmm(x, settings);
    };
    // The features have 2N entries; const generics cannot compute 2N, so each N is written out.
    match N {
        1 => cluster_with_direction::<N, 2>(x, v, weight, settings),
        2 => cluster_with_direction::<N, 4>(x, v, weight, settings),
        3 => cluster_with_direction::<N, 6>(x, v, weight, settings),
        4 => cluster_with_direction::<N, 8>(x, v, weight, settings),
        5 => cluster_with_direction::<N, 10>(x, v, weight, settings),
        6 => cluster_with_direction::<N, 12>(x, v, weight, settings),
        _ => Err(Error::UnsupportedDimension { found: N }),
    }
}

/// The position marginal of a GMM on (position, scaled velocity direction) features, F = 2N.
fn cluster_with_direction<const N: usize, const F: usize>(
    x: &[SVector<f64, N>],
    v: &[SVector<f64, N>],
    weight: f64,
    settings: &GmmSettings,
) -> Result<(Gmm<N>, Vec<(usize, f64)>), Error> {
    debug_assert_eq!(F, 2 * N);
    let mean = x.iter().sum::<SVector<f64, N>>() / x.len() as f64;
    let std = (x.iter().map(|p| (p - mean).norm_squared()).sum::<f64>() / x.len() as f64).sqrt();
    let scale = weight * std;
    let features: Vec<SVector<f64, F>> = x
        .iter()
        .zip(v)
        .map(|(p, d)| {
            let u = d / d.norm();
            SVector::from_fn(|i, _| if i < N { p[i] } else { scale * u[i - N] })
        })
        .collect();
    let (gf, bic) = select_gmm(&features, settings)?;
    let g = Gmm {
        weights: gf.weights.clone(),
        means: gf
            .means
            .iter()
            .map(|m| m.fixed_rows::<N>(0).into_owned())
            .collect(),
        covariances: gf
            .covariances
            .iter()
            .map(|c| c.fixed_view::<N, N>(0, 0).into_owned())
            .collect(),
        log_likelihood: gf.log_likelihood,
        bic: gf.bic,
    };
    Ok((g, bic))
}
