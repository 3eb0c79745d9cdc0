//! Reproduction metrics used by peers (docs/math.md, "LPV-DS learning"): mean velocity error over
//! the demonstration points, RMSE after resampling demonstration and reproduction by arc length,
//! DTW distance, and convergence from every demonstration start.
//!
//! Every function takes states of any dimension N (2 for LASA, 3 for CLFD positions) and
//! checks its input (sizes, finiteness, the documented maxima below) and returns a
//! typed error rather than a panic, an unbounded allocation or a NaN metric.

use crate::error::{check_count, check_non_negative, check_positive};
use crate::lpv::check_demonstrations;
use crate::{Error, Trajectory};
use ds_models::DynamicalSystem;
use nalgebra::SVector;

/// Number of arc-length samples compared.
pub const RESAMPLE: usize = 200;

/// The most RK4 steps of one [`reproduce`] ([`evaluate`] takes three times a demonstration's
/// number of samples).
pub const MAX_REPRODUCTION_STEPS: usize = 10_000_000;

/// The most points [`resample_by_arc_length`] returns.
pub const MAX_RESAMPLE: usize = 1_000_000;

/// The most cells (n x m) of a [`dtw`] table (time O(n m), memory O(m)).
pub const MAX_DTW_CELLS: usize = 1 << 26;

/// Metrics of one model on a set of demonstrations (state units: metres, m/s).
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// mean_i ||f(x_i) - v_i|| over all demonstration points (the final sample excluded).
    pub velocity_error: f64,
    /// Mean over demonstrations of the arc-length RMSE between demonstration and reproduction.
    pub rmse: f64,
    /// Mean over demonstrations of the DTW distance (mean matched distance).
    pub dtw: f64,
    /// Whether every reproduction ends within `tolerance` of the attractor.
    pub converged: bool,
    /// The largest final distance to the attractor.
    pub worst_final_distance: f64,
}

fn finite<const N: usize>(x: &SVector<f64, N>) -> bool {
    x.iter().all(|c| c.is_finite())
}

/// The first non-finite point of a list, as [`Error::NonFiniteData`].
fn check_points<const N: usize>(
    what: &'static str,
    points: &[SVector<f64, N>],
) -> Result<(), Error> {
    match points.iter().position(|p| !finite(p)) {
        Some(index) => Err(Error::NonFiniteData { what, index }),
        None => Ok(()),
    }
}

/// Integrates the DS from `start` (finite) with RK4 at `dt` (s, finite, > 0) for `steps` steps
/// (at most [`MAX_REPRODUCTION_STEPS`]); returns the `steps + 1` states. A state that leaves the
/// finite numbers (the model's velocity overflowing or NaN) is
/// [`Error::ReproductionNotFinite`].
pub fn reproduce<D: DynamicalSystem<N> + ?Sized, const N: usize>(
    ds: &D,
    start: SVector<f64, N>,
    dt: f64,
    steps: usize,
) -> Result<Vec<SVector<f64, N>>, Error> {
    if !finite(&start) {
        return Err(Error::NotFinite {
            what: "reproduction start",
        });
    }
    check_positive("dt", dt)?;
    check_count("reproduction steps", steps, 0, MAX_REPRODUCTION_STEPS)?;
    let mut x = start;
    let mut out = Vec::with_capacity(steps + 1);
    out.push(x);
    for step in 1..=steps {
        let k1 = ds.velocity(&x);
        let k2 = ds.velocity(&(x + 0.5 * dt * k1));
        let k3 = ds.velocity(&(x + 0.5 * dt * k2));
        let k4 = ds.velocity(&(x + dt * k3));
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        if !finite(&x) {
            return Err(Error::ReproductionNotFinite {
                step,
                state: x.iter().copied().collect(),
            });
        }
        out.push(x);
    }
    Ok(out)
}

/// `m` points (2 to [`MAX_RESAMPLE`]) equally spaced in arc length along the polyline `path`
/// (at least one point, all finite). A path whose length overflows f64 is [`Error::Overflow`].
pub fn resample_by_arc_length<const N: usize>(
    path: &[SVector<f64, N>],
    m: usize,
) -> Result<Vec<SVector<f64, N>>, Error> {
    check_count("resampled points", m, 2, MAX_RESAMPLE)?;
    if path.is_empty() {
        return Err(Error::TooFewSamples {
            what: "arc-length resampling",
            needed: 1,
            found: 0,
        });
    }
    check_points("path point", path)?;
    let mut cumulative = Vec::with_capacity(path.len());
    cumulative.push(0.0);
    for w in path.windows(2) {
        cumulative.push(cumulative[cumulative.len() - 1] + (w[1] - w[0]).norm());
    }
    let total = cumulative[cumulative.len() - 1];
    if !total.is_finite() {
        return Err(Error::Overflow {
            step: "arc-length resampling (the path's length)",
        });
    }
    let mut out = Vec::with_capacity(m);
    let mut seg = 0;
    for j in 0..m {
        if path.len() < 2 || total == 0.0 {
            out.push(path[0]);
            continue;
        }
        let s = total * j as f64 / (m - 1) as f64;
        while seg + 2 < cumulative.len() && cumulative[seg + 1] < s {
            seg += 1;
        }
        let len = cumulative[seg + 1] - cumulative[seg];
        let t = if len > 0.0 {
            ((s - cumulative[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(path[seg] + t * (path[seg + 1] - path[seg]));
    }
    Ok(out)
}

/// Root mean square of the pointwise distances of two equally long, non-empty, finite point
/// lists.
pub fn rmse<const N: usize>(a: &[SVector<f64, N>], b: &[SVector<f64, N>]) -> Result<f64, Error> {
    if a.len() != b.len() {
        return Err(Error::SizeMismatch {
            what: "RMSE point lists (equal lengths)",
            expected: a.len(),
            found: b.len(),
        });
    }
    if a.is_empty() {
        return Err(Error::TooFewSamples {
            what: "RMSE",
            needed: 1,
            found: 0,
        });
    }
    check_points("RMSE point", a)?;
    check_points("RMSE point", b)?;
    let value = (a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm_squared())
        .sum::<f64>()
        / a.len() as f64)
        .sqrt();
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::Overflow { step: "RMSE" })
    }
}

/// Dynamic time warping with the Euclidean cost, normalised by the length of the warping path:
/// two non-empty, finite point lists with at most [`MAX_DTW_CELLS`] pairs.
pub fn dtw<const N: usize>(a: &[SVector<f64, N>], b: &[SVector<f64, N>]) -> Result<f64, Error> {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return Err(Error::TooFewSamples {
            what: "DTW",
            needed: 1,
            found: 0,
        });
    }
    let cells = n.saturating_mul(m);
    check_count("DTW cells (n x m)", cells, 1, MAX_DTW_CELLS)?;
    check_points("DTW point", a)?;
    check_points("DTW point", b)?;
    // Two rows of cost[i][j] and the path length that achieved it (row i - 1 and row i).
    let mut previous = vec![(f64::INFINITY, 0usize); m + 1];
    let mut current = vec![(f64::INFINITY, 0usize); m + 1];
    previous[0] = (0.0, 0);
    for i in 1..=n {
        current[0] = (f64::INFINITY, 0);
        for j in 1..=m {
            let d = (a[i - 1] - b[j - 1]).norm();
            let options = [previous[j - 1], previous[j], current[j - 1]];
            let best = options
                .iter()
                .copied()
                .min_by(|p, q| p.0.total_cmp(&q.0))
                .unwrap_or(options[0]);
            current[j] = (d + best.0, best.1 + 1);
        }
        std::mem::swap(&mut previous, &mut current);
    }
    let (cost, length) = previous[m];
    let value = cost / length.max(1) as f64;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::Overflow { step: "DTW" })
    }
}

/// Evaluates a DS on demonstrations sampled every `dt` seconds (finite, > 0): reproductions
/// start at each demonstration's first point and run for three times its duration; convergence
/// means ending within `tolerance` (m, finite, >= 0) of the attractor.
///
/// The demonstrations are checked as the learners check them (at least one; equal lengths; at
/// least two samples each; finite, naming the demonstration and sample). A model velocity that
/// is not finite at a sample or along a reproduction is [`Error::ModelNotFinite`], never a NaN
/// metric or a "converged" verdict.
pub fn evaluate<D: DynamicalSystem<N> + ?Sized, const N: usize>(
    ds: &D,
    demonstrations: &[Trajectory<N>],
    dt: f64,
    tolerance: f64,
) -> Result<Evaluation, Error> {
    check_positive("dt", dt)?;
    check_non_negative("tolerance", tolerance)?;
    if demonstrations.is_empty() {
        return Err(Error::TooFewSamples {
            what: "evaluation (demonstrations)",
            needed: 1,
            found: 0,
        });
    }
    check_demonstrations(demonstrations)?;
    if let Some((k, d)) = demonstrations
        .iter()
        .enumerate()
        .find(|(_, d)| d.positions.len() < 2)
    {
        return Err(Error::DemonstrationTooShort {
            demonstration: k,
            samples: d.positions.len(),
            needed: 2,
        });
    }
    let (mut verr, mut count) = (0.0, 0usize);
    let (mut rmse_sum, mut dtw_sum) = (0.0, 0.0);
    let mut worst: f64 = 0.0;
    for (k, d) in demonstrations.iter().enumerate() {
        let n = d.positions.len();
        for i in 0..n - 1 {
            let f = ds.velocity(&d.positions[i]);
            if !finite(&f) {
                let x = d.positions[i];
                return Err(Error::ModelNotFinite {
                    demonstration: k,
                    state: x.iter().copied().collect(),
                    during: "a sample",
                });
            }
            verr += (f - d.velocities[i]).norm();
            count += 1;
        }
        let steps = n.saturating_mul(3);
        let path = match reproduce(ds, d.positions[0], dt, steps) {
            Err(Error::ReproductionNotFinite { state, .. }) => {
                return Err(Error::ModelNotFinite {
                    demonstration: k,
                    state,
                    during: "the reproduction",
                })
            }
            other => other?,
        };
        let end = path[path.len() - 1];
        worst = worst.max((end - ds.attractor()).norm());
        let a = resample_by_arc_length(&d.positions, RESAMPLE)?;
        let b = resample_by_arc_length(&path, RESAMPLE)?;
        rmse_sum += rmse(&a, &b)?;
        dtw_sum += dtw(&a, &b)?;
    }
    let k = demonstrations.len() as f64;
    let evaluation = Evaluation {
        velocity_error: verr / count as f64,
        rmse: rmse_sum / k,
        dtw: dtw_sum / k,
        converged: worst <= tolerance,
        worst_final_distance: worst,
    };
    if [
        evaluation.velocity_error,
        evaluation.rmse,
        evaluation.dtw,
        evaluation.worst_final_distance,
    ]
    .iter()
    .all(|v| v.is_finite())
    {
        Ok(evaluation)
    } else {
        Err(Error::Overflow {
            step: "evaluation (a metric)",
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn resampling_and_distances_on_known_curves() {
        let line: Vec<_> = [0.0, 0.1, 0.5, 1.0]
            .iter()
            .map(|&x| Vector2::new(x, 0.0))
            .collect();
        let r = resample_by_arc_length(&line, 11).unwrap();
        for (j, p) in r.iter().enumerate() {
            assert!((p.x - j as f64 / 10.0).abs() < 1e-12 && p.y == 0.0);
        }
        let shifted: Vec<_> = r.iter().map(|p| p + Vector2::new(0.0, 0.3)).collect();
        assert!((rmse(&r, &shifted).unwrap() - 0.3).abs() < 1e-12);
        assert!((dtw(&r, &shifted).unwrap() - 0.3).abs() < 1e-12);
        // DTW forgives a time shift that RMSE does not.
        let a: Vec<_> = (0..50)
            .map(|i| Vector2::new((i as f64 * 0.2).sin(), 0.0))
            .collect();
        let b: Vec<_> = (0..50)
            .map(|i| Vector2::new((i as f64 * 0.2 - 0.4).sin(), 0.0))
            .collect();
        assert!(dtw(&a, &b).unwrap() < 0.5 * rmse(&a, &b).unwrap());
    }

    /// The metrics in 3-D: a planar curve embedded in 3-D and rotated keeps its 2-D metrics
    /// (they depend on distances only), and a helix resampled by arc length has equal steps.
    #[test]
    fn the_metrics_in_3d_agree_with_2d_on_an_embedded_curve() {
        let q = nalgebra::Rotation3::from_euler_angles(0.4, -1.1, 0.7);
        let offset = nalgebra::Vector3::new(0.3, -0.2, 0.5);
        let embed = |p: &Vector2<f64>| q * nalgebra::Vector3::new(p.x, p.y, 0.0) + offset;
        let a: Vec<_> = (0..80)
            .map(|i| Vector2::new((i as f64 * 0.05).cos(), (i as f64 * 0.11).sin()))
            .collect();
        let b: Vec<_> = (0..60)
            .map(|i| Vector2::new(1.1 * (i as f64 * 0.07).cos(), (i as f64 * 0.13).sin()))
            .collect();
        let (a2, b2) = (
            resample_by_arc_length(&a, 50).unwrap(),
            resample_by_arc_length(&b, 50).unwrap(),
        );
        let a3: Vec<_> = a.iter().map(embed).collect();
        let b3: Vec<_> = b.iter().map(embed).collect();
        let (a3, b3) = (
            resample_by_arc_length(&a3, 50).unwrap(),
            resample_by_arc_length(&b3, 50).unwrap(),
        );
        for (p2, p3) in a2.iter().zip(&a3) {
            assert!((embed(p2) - p3).norm() < 1e-12);
        }
        assert!((rmse(&a2, &b2).unwrap() - rmse(&a3, &b3).unwrap()).abs() < 1e-12);
        assert!((dtw(&a2, &b2).unwrap() - dtw(&a3, &b3).unwrap()).abs() < 1e-12);
        let helix: Vec<_> = (0..2000)
            .map(|i| {
                let t = i as f64 * 0.01;
                nalgebra::Vector3::new(t.cos(), t.sin(), 0.5 * t)
            })
            .collect();
        let r = resample_by_arc_length(&helix, 101).unwrap();
        let steps: Vec<f64> = r.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!(steps.iter().all(|s| (s - mean).abs() < 1e-4 * mean));
        assert_eq!(r[0], helix[0]);
        assert!((r[100] - helix[1999]).norm() < 1e-12);
    }
}
