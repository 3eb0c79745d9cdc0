//! The per-step core on plain data: barrier constraints and the minimum-norm correction.
//!
//! A barrier (value b, gradient grad b, gain a) asks grad b . (f + u) + a b >= 0 (paper, Eq.
//! qp-safety); on the correction u this is the half-space grad b . u >= -(grad b . f + a b). The
//! filters solve min 1/2 ||u||^2 (+ w delta^2 with the Lyapunov slack, Eq. qp-safety1) over such
//! half-spaces:
//! - one constraint: the closed-form projection [`project_one`] (exact);
//! - up to [`MAX_ROWS`] constraints: [`solve_small`], exact by enumerating the active sets of the
//!   KKT conditions;
//! - any number: [`crate::ClarabelQp`], Clarabel's interior point method set up once.

use ds_models::all_finite;
use nalgebra::SVector;

/// The most constraints [`solve_small`] takes (2^4 active sets).
pub const MAX_ROWS: usize = 4;

/// Relative feasibility tolerance of the exact solvers (relative to the size of the terms of each
/// row, so that ill-conditioned but feasible corners are accepted).
const FEAS_TOL: f64 = 1e-10;

/// A barrier function sample: b(x), grad b(x) and the class-K gain a (1/s) of
/// grad b . (f + u) + a b >= 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Barrier<const N: usize> {
    /// b(x) (V or h), length unit.
    pub value: f64,
    /// grad b(x).
    pub gradient: SVector<f64, N>,
    /// a > 0 (1/s).
    pub gain: f64,
}

impl<const N: usize> Barrier<N> {
    /// The half-space grad b . u >= -(grad b . f + a b) on the correction u for the nominal f.
    #[inline]
    pub fn constraint(&self, nominal: &SVector<f64, N>) -> Constraint<N> {
        Constraint {
            normal: self.gradient,
            slack: 0.0,
            bound: -(self.gradient.dot(nominal) + self.gain * self.value),
        }
    }
}

/// A linear constraint normal . u + slack * delta >= bound on the correction u and the slack
/// variable delta (`slack` is 0 for hard constraints).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constraint<const N: usize> {
    /// Coefficients of u.
    pub normal: SVector<f64, N>,
    /// Coefficient of the slack delta.
    pub slack: f64,
    /// Right-hand side.
    pub bound: f64,
}

impl<const N: usize> Constraint<N> {
    /// How much the constraint is violated at (u, delta) (<= 0 when satisfied).
    #[inline]
    pub fn violation(&self, u: &SVector<f64, N>, delta: f64) -> f64 {
        self.bound - self.normal.dot(u) - self.slack * delta
    }

    /// The size of the terms of the row at (u, delta), for relative tolerances.
    fn scale(&self, u: &SVector<f64, N>, delta: f64) -> f64 {
        1.0 + self.bound.abs() + self.normal.norm() * u.norm() + (self.slack * delta).abs()
    }
}

/// The minimiser of a small QP: the correction and the slack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSolution<const N: usize> {
    /// u.
    pub correction: SVector<f64, N>,
    /// delta (0 without slack).
    pub slack: f64,
    /// How many constraints are active at the solution.
    pub active: usize,
}

impl<const N: usize> Constraint<N> {
    /// Whether every coefficient is finite (a NaN row would compare as satisfied).
    #[inline]
    pub fn is_finite(&self) -> bool {
        all_finite(&self.normal) && self.slack.is_finite() && self.bound.is_finite()
    }
}

/// The exact minimum-norm correction for one constraint normal . u >= bound:
/// u = max(0, bound) / ||normal||^2 normal (docs/math.md, "Which filter is safe from V < 0").
/// `None` when the constraint cannot be met (zero normal and positive bound) or is not finite.
#[inline]
pub fn project_one<const N: usize>(c: &Constraint<N>) -> Option<QpSolution<N>> {
    if !c.is_finite() {
        return None;
    }
    if c.bound <= 0.0 {
        return Some(QpSolution {
            correction: SVector::zeros(),
            slack: 0.0,
            active: 0,
        });
    }
    let n2 = c.normal.norm_squared();
    if n2 <= f64::MIN_POSITIVE {
        return None;
    }
    Some(QpSolution {
        correction: c.normal * (c.bound / n2),
        slack: 0.0,
        active: 1,
    })
}

/// min 1/2 ||u||^2 + w delta^2 subject to the rows (at most [`MAX_ROWS`]), exactly: every active
/// set A is tried, its KKT system (G_A H^-1 G_A^T) lambda = b_A solved, and the point with
/// lambda >= 0 that satisfies every row is returned (unique: the problem is strictly convex).
/// `slack_weight` w > 0 enables the slack variable delta (then add the row delta >= 0 yourself if
/// it must be non-negative); `None` fixes delta = 0.
///
/// Returns `None` when the rows are infeasible, more than [`MAX_ROWS`] are given, a row is not
/// finite or the slack weight is not finite and positive (docs/math.md, "Non-finite values").
pub fn solve_small<const N: usize>(
    rows: &[Constraint<N>],
    slack_weight: Option<f64>,
) -> Option<QpSolution<N>> {
    let m = rows.len();
    if m > MAX_ROWS
        || !rows.iter().all(Constraint::is_finite)
        || slack_weight.is_some_and(|w| !(w.is_finite() && w > 0.0))
    {
        return None;
    }
    // H^-1 on the slack coordinate: 1 / (2 w); 0 freezes delta.
    let slack_inv = slack_weight.map_or(0.0, |w| 0.5 / w);
    let mut best: Option<(f64, QpSolution<N>)> = None;
    for mask in 0u32..(1 << m) {
        let mut idx = [0usize; MAX_ROWS];
        let mut k = 0;
        for (i, slot) in (0..m).filter(|i| mask & (1 << i) != 0).zip(0..) {
            idx[slot] = i;
            k += 1;
        }
        // Gram matrix and right-hand side of the active rows.
        let mut gram = [[0.0; MAX_ROWS]; MAX_ROWS];
        let mut rhs = [0.0; MAX_ROWS];
        for a in 0..k {
            let ra = &rows[idx[a]];
            rhs[a] = ra.bound;
            for b in 0..k {
                let rb = &rows[idx[b]];
                gram[a][b] = ra.normal.dot(&rb.normal) + ra.slack * rb.slack * slack_inv;
            }
        }
        let Some(lambda) = solve_dense(&mut gram, &mut rhs, k) else {
            continue;
        };
        let lambda_scale = lambda[..k].iter().fold(1.0f64, |m, l| m.max(l.abs()));
        if lambda[..k].iter().any(|l| *l < -FEAS_TOL * lambda_scale) {
            continue;
        }
        let mut u = SVector::<f64, N>::zeros();
        let mut delta = 0.0;
        for a in 0..k {
            u += rows[idx[a]].normal * lambda[a];
            delta += rows[idx[a]].slack * slack_inv * lambda[a];
        }
        if rows
            .iter()
            .any(|r| r.violation(&u, delta) > FEAS_TOL * r.scale(&u, delta))
        {
            continue;
        }
        let objective = 0.5 * u.norm_squared() + slack_weight.map_or(0.0, |w| w * delta * delta);
        if best.as_ref().is_none_or(|(o, _)| objective < *o) {
            best = Some((
                objective,
                QpSolution {
                    correction: u,
                    slack: delta,
                    active: k,
                },
            ));
        }
    }
    best.map(|(_, s)| s)
}

/// Solves the k x k system in place by Gaussian elimination with partial pivoting; `None` when it
/// is singular (relative pivot below 1e-13).
fn solve_dense(
    a: &mut [[f64; MAX_ROWS]; MAX_ROWS],
    b: &mut [f64; MAX_ROWS],
    k: usize,
) -> Option<[f64; MAX_ROWS]> {
    let scale = (0..k)
        .flat_map(|i| (0..k).map(move |j| (i, j)))
        .fold(0.0f64, |m, (i, j)| m.max(a[i][j].abs()));
    for col in 0..k {
        let pivot = (col..k).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() <= 1e-13 * scale.max(f64::MIN_POSITIVE) {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in (col + 1)..k {
            let factor = a[row][col] / a[col][col];
            for c in col..k {
                a[row][c] -= factor * a[col][c];
            }
            b[row] -= factor * b[col];
        }
    }
    let mut x = [0.0; MAX_ROWS];
    for row in (0..k).rev() {
        let mut s = b[row];
        for c in (row + 1)..k {
            s -= a[row][c] * x[c];
        }
        x[row] = s / a[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector2;

    fn c(n: (f64, f64), bound: f64) -> Constraint<2> {
        Constraint {
            normal: Vector2::new(n.0, n.1),
            slack: 0.0,
            bound,
        }
    }

    #[test]
    fn one_row_matches_closed_form() {
        let row = c((1.0, 2.0), 3.0);
        let a = project_one(&row).unwrap();
        let b = solve_small(&[row], None).unwrap();
        assert!((a.correction - b.correction).norm() < 1e-15);
        assert!((a.correction - Vector2::new(0.6, 1.2)).norm() < 1e-15);
        assert_eq!(project_one(&c((1.0, 0.0), -1.0)).unwrap().active, 0);
        assert!(project_one(&c((0.0, 0.0), 1.0)).is_none());
    }

    #[test]
    fn two_rows_corner_and_incompatible() {
        // u_x >= 1 and u_y >= 1: the corner (1, 1).
        let s = solve_small(&[c((1.0, 0.0), 1.0), c((0.0, 1.0), 1.0)], None).unwrap();
        assert!((s.correction - Vector2::new(1.0, 1.0)).norm() < 1e-14 && s.active == 2);
        // u_x >= 1 and -u_x >= 0: incompatible.
        assert!(solve_small(&[c((1.0, 0.0), 1.0), c((-1.0, 0.0), 0.0)], None).is_none());
        // Parallel and redundant: the tighter wins.
        let s = solve_small(&[c((1.0, 0.0), 1.0), c((2.0, 0.0), 4.0)], None).unwrap();
        assert!((s.correction - Vector2::new(2.0, 0.0)).norm() < 1e-14);
    }

    #[test]
    fn slack_trades_off_against_the_correction() {
        // -u_x + delta >= 1 (a relaxable constraint), delta >= 0, cost 1/2 u^2 + w delta^2:
        // u_x = delta - 1 and d/d delta [1/2 (delta - 1)^2 + w delta^2] = 0 gives
        // delta = 1 / (1 + 2w), u_x = -2w / (1 + 2w).
        let rows = [
            Constraint {
                normal: Vector2::new(-1.0, 0.0),
                slack: 1.0,
                bound: 1.0,
            },
            Constraint {
                normal: Vector2::zeros(),
                slack: 1.0,
                bound: 0.0,
            },
        ];
        let w = 2.0;
        let s = solve_small(&rows, Some(w)).unwrap();
        assert!((s.slack - 1.0 / (1.0 + 2.0 * w)).abs() < 1e-14);
        assert!((s.correction.x + 2.0 * w / (1.0 + 2.0 * w)).abs() < 1e-14);
        // Without the slack the row is hard: u_x = -1.
        let hard = solve_small(&rows[..1], None).unwrap();
        assert!((hard.correction.x + 1.0).abs() < 1e-14);
    }
}
