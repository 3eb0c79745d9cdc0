//! Learning stable DS from demonstrations.
//!
//! The LPV-DS of the paper's Sec. "LPV-DS": [`fit_lpvds`] clusters the demonstrations with a
//! GMM ([`select_gmm`]: k-means++, EM, K by BIC; deterministic for a seed), finds a Lyapunov matrix
//! P from the data and then the A_k by least squares under A_k^T P + P A_k <= -eps I, both with
//! Clarabel's second-order cones (2-D LMIs need no SDP and no BLAS). The result is certified by
//! `ds_models::LpvDs::new`, and an uncertified model is never returned.
//!
//! [`import_lpvds_json`] reads the output of the public Python `lpvds` package; [`evaluation`]
//! holds the reproduction metrics (velocity error, arc-length RMSE, DTW, convergence).
//!
//! Invariants: no I/O (JSON comes in as text), no clock (callers time the fit), progress through a
//! callback; SI units.

mod error;
pub mod evaluation;
mod gmm;
mod import;
mod lpv;
mod rng;
mod stability;

pub use error::Error;
pub use gmm::{fit_gmm, select_gmm, Gmm, GmmSettings};
pub use import::import_lpvds_json;
pub use lpv::{fit_lpvds, ClusterFeatures, LpvFit, LpvSettings, Stage, Trajectory};
pub use rng::SplitMix64;
pub use stability::{common_lyapunov, lyapunov_from_data, matrices_from_data};
