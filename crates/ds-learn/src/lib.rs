//! Learning stable DS from demonstrations.
//!
//! The LPV-DS of the paper's Sec. "LPV-DS": [`fit_lpvds`] clusters the demonstrations with a
//! GMM ([`select_gmm`]: k-means++, EM, K by BIC; deterministic for a seed), finds a Lyapunov matrix
//! P from the data and then the A_k by least squares under A_k^T P + P A_k <= -eps I. In 2-D both
//! are Clarabel problems with second-order cones (2-D LMIs need no SDP and no BLAS); in N-D
//! (N = 3 to [`MAX_DIMENSION`], e.g. a task-space position) they are semidefinite programs on
//! Clarabel's PSD cones, behind the `sdp` feature (BLAS/LAPACK from the system OpenBLAS, Debian
//! package `libopenblas-dev`). The result is certified by `ds_models::LpvDs::new`, and an
//! uncertified model is never returned.
//!
//! The diffeomorphic latent-space DS of Sec. "Latent-Space DS": [`fit_latent_ds`] fits the
//! coupling-layer bijection psi by velocity matching on the same tape as the Neural ODE.
//!
//! Models of the public Python `lpvds` package are read by `datasets::parse_lpvds_json` (file
//! formats are I/O, not this crate's); [`common_lyapunov`] certifies one that comes without P.
//! [`evaluation`] holds the reproduction metrics (velocity error, arc-length RMSE, DTW,
//! convergence).
//! [`ValueTargets`] are the clipped rollout targets of the value network V_theta
//! ([`fit_value_network`]) and [`ValueAccuracy`] its errors and false-safe states against the
//! exact V.
//!
//! Bad input is a typed [`Error`] naming the culprit with its number, never a panic, a hang or a
//! NaN result: demonstrations are checked once for all consumers (equal lengths, finite samples,
//! naming the demonstration and sample), [`fit_lpvds`] refuses demonstrations that do not converge
//! to the attractor ([`LpvSettings::convergence_tolerance`]), and every setting has a documented,
//! checked range, with maxima where a value would otherwise bound time or memory
//! ([`MAX_COMPONENTS`], [`MAX_EM_ITERATIONS`], [`MAX_CANDIDATES`], [`MAX_TRAINING_ITERATIONS`], and
//! the limits in [`evaluation`]).
//!
//! Invariants: no I/O (no files, no parsing of file formats), no clock (callers time the fit), progress through a
//! callback; SI units. Independent candidate fits run on scoped threads, picked in a fixed order.
//!
//! # Examples
//! ```
//! use ds_learn::{fit_lpvds, LpvSettings, Trajectory};
//! use ds_models::DynamicalSystem;
//! use nalgebra::{Matrix2, Vector2};
//!
//! // Demonstrations of a clockwise spiral into the origin (what LASA would give, in metres).
//! let a = Matrix2::new(-1.0, 2.0, -2.0, -1.0);
//! let demos: Vec<Trajectory> = (0..3)
//!     .map(|k| {
//!         let mut x = 0.05 * Vector2::new((k as f64).cos(), (k as f64).sin());
//!         let (mut positions, mut velocities) = (vec![], vec![]);
//!         for _ in 0..400 {
//!             positions.push(x);
//!             velocities.push(a * x);
//!             x += 0.01 * (a * x);
//!         }
//!         Trajectory { positions, velocities }
//!     })
//!     .collect();
//! let fit = fit_lpvds(&demos, Vector2::zeros(), &LpvSettings::default(), &mut |_| {})?;
//! // The model is certified, and reproduces the demonstrated velocities closely.
//! assert!(fit.ds.certificate().decay_rate() > 0.0);
//! let x = demos[1].positions[50];
//! assert!((fit.ds.velocity(&x) - a * x).norm() < 0.05 * (a * x).norm());
//! # Ok::<(), ds_learn::Error>(())
//! ```

mod error;
pub mod evaluation;
mod gmm;
mod latent;
mod lieflow;
mod lpv;
mod nn;
mod node;
mod rng;
mod stability;
pub mod tape;
mod value_net;
mod value_targets;

pub use error::Error;
pub use gmm::{fit_gmm, select_gmm, Gmm, GmmSettings, MAX_COMPONENTS, MAX_EM_ITERATIONS};
pub use latent::{fit_latent_ds, LatentFit, LatentProgress, LatentSettings};
pub use lieflow::{
    chart_trajectories, evaluate_lieflow, fit_lieflow, goal_pose, LieFlowFit, LieFlowProgress,
    LieFlowSettings, PoseEvaluation, MAX_CHART_ANGLE, SETTLING_WINDOW,
};
pub use lpv::{
    fit_lpvds, ClusterFeatures, LpvFit, LpvSettings, Stage, Trajectory, MAX_CANDIDATES,
    MAX_DIMENSION,
};
pub use nn::MAX_TRAINING_ITERATIONS;
pub use node::{fit_stable_node, NodeFit, NodeProgress, NodeSettings};
pub use rng::SplitMix64;
pub use stability::{common_lyapunov, lyapunov_from_data, matrices_from_data};
pub use value_net::{fit_value_network, ValueNetFit, ValueNetProgress, ValueNetSettings};
pub use value_targets::{ValueAccuracy, ValueTargets};
