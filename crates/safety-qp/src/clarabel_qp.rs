//! The general QP path: Clarabel's interior-point solver, set up once and updated per tick.

use crate::qp::{Constraint, QpSolution};
use crate::Error;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::SVector;

/// The most rows a [`ClarabelQp`] is set up for (its dense constraint matrix holds
/// rows x (N + 1) numbers).
pub const MAX_CLARABEL_ROWS: usize = 10_000;

/// min 1/2 ||u||^2 (+ w delta^2) subject to a fixed number of rows normal . u + slack delta >= bound,
/// solved by Clarabel. The problem structure (a dense constraint matrix, all entries stored) is
/// set up once in [`ClarabelQp::new`]; each [`ClarabelQp::solve`] only updates A's values and b
/// (presolve is off so that data updates are allowed). Clarabel itself allocates a few small
/// buffers per solve (measured in `tests/it/clarabel.rs`, see docs/benchmarks.md); use
/// [`crate::solve_small`] on the control path where it applies (up to 4 rows), it is exact and
/// faster.
pub struct ClarabelQp<const N: usize> {
    solver: DefaultSolver<f64>,
    rows: usize,
    with_slack: bool,
    a_values: Vec<f64>,
    b_values: Vec<f64>,
}

impl<const N: usize> ClarabelQp<N> {
    /// A solver for `rows` constraints; `slack_weight` = Some(w), w > 0, adds the slack delta with
    /// cost w delta^2.
    pub fn new(rows: usize, slack_weight: Option<f64>) -> Result<Self, Error> {
        if let Some(w) = slack_weight {
            if !w.is_finite() {
                return Err(Error::NotFinite {
                    what: "slack weight",
                });
            }
            if w <= 0.0 {
                return Err(Error::NotPositive {
                    what: "slack weight",
                    value: w,
                });
            }
        }
        if rows == 0 || rows > MAX_CLARABEL_ROWS {
            return Err(Error::RowCount {
                expected: MAX_CLARABEL_ROWS,
                found: rows,
                context: "ClarabelQp::new takes 1 to MAX_CLARABEL_ROWS rows",
            });
        }
        let with_slack = slack_weight.is_some();
        let n = N + usize::from(with_slack);
        // P = diag(1, ..., 1, 2w) (upper triangle, CSC).
        let p_diag: Vec<f64> = (0..n)
            .map(|j| {
                if j < N {
                    1.0
                } else {
                    2.0 * slack_weight.unwrap_or(1.0)
                }
            })
            .collect();
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), p_diag);
        // Dense A (rows x n), column-major, initially zero.
        let colptr: Vec<usize> = (0..=n).map(|j| j * rows).collect();
        let rowval: Vec<usize> = (0..n).flat_map(|_| 0..rows).collect();
        let a_values = vec![0.0; rows * n];
        let a = CscMatrix::new(rows, n, colptr, rowval, a_values.clone());
        let b_values = vec![0.0; rows];
        let q = vec![0.0; n];
        let settings: DefaultSettings<f64> = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(100)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .build()
            .map_err(|e| Error::Solver {
                reason: format!("{e:?}"),
            })?;
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        let solver = DefaultSolver::new(&p, &q, &a, &b_values, &cones, settings).map_err(|e| {
            Error::Solver {
                reason: e.to_string(),
            }
        })?;
        Ok(Self {
            solver,
            rows,
            with_slack,
            a_values,
            b_values,
        })
    }

    /// The number of rows this solver was set up for.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Solves for the given rows (exactly [`ClarabelQp::rows`] of them). `Ok(None)` when Clarabel
    /// certifies infeasibility; an error when it stops for another reason (iteration limit,
    /// numerical trouble) or the row count is wrong.
    pub fn solve(&mut self, rows: &[Constraint<N>]) -> Result<Option<QpSolution<N>>, Error> {
        if rows.len() != self.rows {
            return Err(Error::RowCount {
                expected: self.rows,
                found: rows.len(),
                context: "ClarabelQp::solve takes exactly the rows it was set up for",
            });
        }
        if !rows.iter().all(Constraint::is_finite) {
            return Err(Error::NotFinite {
                what: "a constraint row",
            });
        }
        let m = self.rows;
        // A z + s = b, s >= 0  <=>  normal . u + slack delta >= bound with A = -[normal, slack].
        for (i, r) in rows.iter().enumerate() {
            for j in 0..N {
                self.a_values[j * m + i] = -r.normal[j];
            }
            if self.with_slack {
                self.a_values[N * m + i] = -r.slack;
            }
            self.b_values[i] = -r.bound;
        }
        let reason = |e: clarabel::solver::DataUpdateError| Error::Solver {
            reason: e.to_string(),
        };
        self.solver.update_A(&self.a_values).map_err(reason)?;
        self.solver.update_b(&self.b_values).map_err(reason)?;
        self.solver.solve();
        match self.solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let x = &self.solver.solution.x;
                let correction = SVector::<f64, N>::from_fn(|j, _| x[j]);
                let slack = if self.with_slack { x[N] } else { 0.0 };
                let active = rows
                    .iter()
                    .filter(|r| {
                        r.violation(&correction, slack).abs() < 1e-7 * (1.0 + r.bound.abs())
                    })
                    .count();
                Ok(Some(QpSolution {
                    correction,
                    slack,
                    active,
                }))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(None),
            other => Err(Error::Solver {
                reason: format!("stopped with status {other:?}"),
            }),
        }
    }
}
