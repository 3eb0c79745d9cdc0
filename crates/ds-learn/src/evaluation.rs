//! Reproduction metrics used by peers (MATH-NOTES, "LPV-DS learning"): mean velocity error over
//! the demonstration points, RMSE after resampling demonstration and reproduction by arc length,
//! DTW distance, and convergence from every demonstration start.

use crate::Trajectory;
use ds_models::DynamicalSystem;
use nalgebra::Vector2;

/// Number of arc-length samples compared.
pub const RESAMPLE: usize = 200;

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

/// Integrates the DS from `start` with RK4 at `dt` for `steps` steps.
pub fn reproduce<D: DynamicalSystem<2> + ?Sized>(
    ds: &D,
    start: Vector2<f64>,
    dt: f64,
    steps: usize,
) -> Vec<Vector2<f64>> {
    let mut x = start;
    let mut out = Vec::with_capacity(steps + 1);
    out.push(x);
    for _ in 0..steps {
        let k1 = ds.velocity(&x);
        let k2 = ds.velocity(&(x + 0.5 * dt * k1));
        let k3 = ds.velocity(&(x + 0.5 * dt * k2));
        let k4 = ds.velocity(&(x + dt * k3));
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        out.push(x);
    }
    out
}

/// `m` points equally spaced in arc length along the polyline (m >= 2).
pub fn resample_by_arc_length(path: &[Vector2<f64>], m: usize) -> Vec<Vector2<f64>> {
    let mut cumulative = vec![0.0];
    for w in path.windows(2) {
        cumulative.push(cumulative[cumulative.len() - 1] + (w[1] - w[0]).norm());
    }
    let total = *cumulative.last().unwrap_or(&0.0);
    let mut out = Vec::with_capacity(m);
    let mut seg = 0;
    for j in 0..m {
        let s = total * j as f64 / (m - 1).max(1) as f64;
        while seg + 2 < cumulative.len() && cumulative[seg + 1] < s {
            seg += 1;
        }
        if path.len() < 2 || total == 0.0 {
            out.push(path.first().copied().unwrap_or_else(Vector2::zeros));
            continue;
        }
        let len = cumulative[seg + 1] - cumulative[seg];
        let t = if len > 0.0 {
            ((s - cumulative[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(path[seg] + t * (path[seg + 1] - path[seg]));
    }
    out
}

/// Root mean square of the pointwise distances of two equally long point lists.
pub fn rmse(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    (a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm_squared())
        .sum::<f64>()
        / a.len().max(1) as f64)
        .sqrt()
}

/// Dynamic time warping with the Euclidean cost, normalised by the length of the warping path.
pub fn dtw(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return 0.0;
    }
    // cost[i][j] and the path length that achieved it.
    let mut cost = vec![f64::INFINITY; (n + 1) * (m + 1)];
    let mut length = vec![0usize; (n + 1) * (m + 1)];
    cost[0] = 0.0;
    let at = |i: usize, j: usize| i * (m + 1) + j;
    for i in 1..=n {
        for j in 1..=m {
            let d = (a[i - 1] - b[j - 1]).norm();
            let options = [at(i - 1, j - 1), at(i - 1, j), at(i, j - 1)];
            let best = options
                .iter()
                .copied()
                .min_by(|&p, &q| cost[p].total_cmp(&cost[q]))
                .unwrap_or(options[0]);
            cost[at(i, j)] = d + cost[best];
            length[at(i, j)] = length[best] + 1;
        }
    }
    cost[at(n, m)] / length[at(n, m)].max(1) as f64
}

/// Evaluates a DS on demonstrations sampled every `dt` seconds: reproductions start at each
/// demonstration's first point and run for three times its duration; convergence means ending
/// within `tolerance` of the attractor.
pub fn evaluate<D: DynamicalSystem<2> + ?Sized>(
    ds: &D,
    demonstrations: &[Trajectory],
    dt: f64,
    tolerance: f64,
) -> Evaluation {
    let (mut verr, mut count) = (0.0, 0usize);
    let (mut rmse_sum, mut dtw_sum) = (0.0, 0.0);
    let mut worst: f64 = 0.0;
    for d in demonstrations {
        let n = d.positions.len();
        for i in 0..n.saturating_sub(1) {
            verr += (ds.velocity(&d.positions[i]) - d.velocities[i]).norm();
            count += 1;
        }
        let path = reproduce(ds, d.positions[0], dt, 3 * n);
        let end = path.last().copied().unwrap_or_else(Vector2::zeros);
        worst = worst.max((end - ds.attractor()).norm());
        let a = resample_by_arc_length(&d.positions, RESAMPLE);
        let b = resample_by_arc_length(&path, RESAMPLE);
        rmse_sum += rmse(&a, &b);
        dtw_sum += dtw(&a, &b);
    }
    let k = demonstrations.len().max(1) as f64;
    Evaluation {
        velocity_error: verr / count.max(1) as f64,
        rmse: rmse_sum / k,
        dtw: dtw_sum / k,
        converged: worst <= tolerance,
        worst_final_distance: worst,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_and_distances_on_known_curves() {
        let line: Vec<_> = [0.0, 0.1, 0.5, 1.0]
            .iter()
            .map(|&x| Vector2::new(x, 0.0))
            .collect();
        let r = resample_by_arc_length(&line, 11);
        for (j, p) in r.iter().enumerate() {
            assert!((p.x - j as f64 / 10.0).abs() < 1e-12 && p.y == 0.0);
        }
        let shifted: Vec<_> = r.iter().map(|p| p + Vector2::new(0.0, 0.3)).collect();
        assert!((rmse(&r, &shifted) - 0.3).abs() < 1e-12);
        assert!((dtw(&r, &shifted) - 0.3).abs() < 1e-12);
        // DTW forgives a time shift that RMSE does not.
        let a: Vec<_> = (0..50)
            .map(|i| Vector2::new((i as f64 * 0.2).sin(), 0.0))
            .collect();
        let b: Vec<_> = (0..50)
            .map(|i| Vector2::new((i as f64 * 0.2 - 0.4).sin(), 0.0))
            .collect();
        assert!(dtw(&a, &b) < 0.5 * rmse(&a, &b));
    }
}
