//! The convex steps of LPV-DS learning in 2-D, solved with Clarabel's second-order cones (a 2x2
//! matrix M is positive semi-definite exactly when (m11 + m22, m11 - m22, 2 m12) lies in the
//! second-order cone, so the LMIs need no SDP solver and no BLAS).

use crate::Error;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix2, Vector2};

/// A dense matrix in Clarabel's column-compressed form, dropping exact zeros.
fn csc(rows: usize, cols: usize, dense: &[Vec<f64>], upper_only: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..cols {
        for (i, row) in dense.iter().enumerate().take(rows) {
            if upper_only && i > j {
                continue;
            }
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// min 1/2 z^T P z + q^T z s.t. b - A z in cones; returns z.
fn solve(
    step: &'static str,
    p: &[Vec<f64>],
    q: &[f64],
    a: &[Vec<f64>],
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Vec<f64>, Error> {
    let n = q.len();
    // Clarabel is only given finite data (NaN or infinity there would be a wrong or no answer).
    let finite = |rows: &[Vec<f64>]| rows.iter().flatten().all(|v| v.is_finite());
    if !(finite(p) && finite(a) && q.iter().chain(b).all(|v| v.is_finite())) {
        return Err(Error::Overflow { step });
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .map_err(|e| Error::Solver {
            step,
            status: format!("{e:?}"),
        })?;
    let pm = csc(n, n, p, true);
    let am = csc(b.len(), n, a, false);
    let mut solver =
        DefaultSolver::new(&pm, q, &am, b, cones, settings).map_err(|e| Error::Solver {
            step,
            status: e.to_string(),
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved
            if solver.solution.x.iter().all(|v| v.is_finite()) =>
        {
            Ok(solver.solution.x.clone())
        }
        SolverStatus::Solved | SolverStatus::AlmostSolved => Err(Error::Solver {
            step,
            status: "a solution with non-finite entries".into(),
        }),
        s => Err(Error::Solver {
            step,
            status: format!("{s:?}"),
        }),
    }
}

/// The P-step: a Lyapunov matrix for the demonstrations. min sum_i t_i subject to
/// t_i >= e_i^T P v_i / (||e_i|| ||v_i||) (the normalised rate of V_L along the data), t_i >= 0,
/// P >= margin I, trace P = 1 (the intended constraint; docs/math.md, "LPV-DS learning", notes
/// that the reference's `P >> 1e-3` means something else). `errors` (x - x*) and `velocities`
/// pair up (same length, at least one, finite); `margin` lies in (0, 0.5).
pub fn lyapunov_from_data(
    errors: &[Vector2<f64>],
    velocities: &[Vector2<f64>],
    margin: f64,
) -> Result<Matrix2<f64>, Error> {
    if velocities.len() != errors.len() {
        return Err(Error::SizeMismatch {
            what: "P-step velocities (one per error)",
            expected: errors.len(),
            found: velocities.len(),
        });
    }
    if errors.is_empty() {
        return Err(Error::TooFewSamples {
            what: "the P-step",
            needed: 1,
            found: 0,
        });
    }
    if !(margin > 0.0 && margin < 0.5) {
        return Err(Error::OutOfRange {
            what: "lyapunov_margin",
            value: margin,
            expected: "in (0, 0.5)",
        });
    }
    for (what, data) in [("P-step error", errors), ("P-step velocity", velocities)] {
        if let Some(index) = data.iter().position(|e| !e.iter().all(|c| c.is_finite())) {
            return Err(Error::NonFiniteData { what, index });
        }
    }
    let m = errors.len();
    // z = (p11, p12, p22, t_1 .. t_m)
    let n = 3 + m;
    let p = vec![vec![0.0; n]; n];
    let mut q = vec![0.0; n];
    q[3..].iter_mut().for_each(|v| *v = 1.0 / m as f64);
    let mut a = Vec::new();
    let mut b = Vec::new();
    // Zero cone: p11 + p22 = 1.
    let mut row = vec![0.0; n];
    row[0] = 1.0;
    row[2] = 1.0;
    a.push(row);
    b.push(1.0);
    // Nonnegative: t_i - rate_i >= 0 and t_i >= 0.
    for (i, (e, v)) in errors.iter().zip(velocities).enumerate() {
        let s = 1.0 / (e.norm() * v.norm()).max(1e-300);
        let mut row = vec![0.0; n];
        row[0] = e.x * v.x * s;
        row[1] = (e.x * v.y + e.y * v.x) * s;
        row[2] = e.y * v.y * s;
        row[3 + i] = -1.0;
        a.push(row);
        b.push(0.0);
    }
    for i in 0..m {
        let mut row = vec![0.0; n];
        row[3 + i] = -1.0;
        a.push(row);
        b.push(0.0);
    }
    // SOC: (p11 + p22 - 2 margin, p11 - p22, 2 p12).
    a.push(
        vec![-1.0, 0.0, -1.0]
            .into_iter()
            .chain(std::iter::repeat_n(0.0, m))
            .collect(),
    );
    b.push(-2.0 * margin);
    a.push(
        vec![-1.0, 0.0, 1.0]
            .into_iter()
            .chain(std::iter::repeat_n(0.0, m))
            .collect(),
    );
    b.push(0.0);
    a.push(
        vec![0.0, -2.0, 0.0]
            .into_iter()
            .chain(std::iter::repeat_n(0.0, m))
            .collect(),
    );
    b.push(0.0);
    let cones = [
        SupportedConeT::ZeroConeT(1),
        SupportedConeT::NonnegativeConeT(2 * m),
        SupportedConeT::SecondOrderConeT(3),
    ];
    let z = solve("P-step", &p, &q, &a, &b, &cones)?;
    Ok(Matrix2::new(z[0], z[1], z[1], z[2]))
}

/// The SOC rows of M = -(A^T P + P A) - margin I >= 0 for A = [[z0, z1], [z2, z3]] at `offset`
/// in a variable vector of length n: returns (rows of A, entries of b).
fn lmi_rows(pm: &Matrix2<f64>, offset: usize, n: usize, margin: f64) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (p11, p12, p22) = (pm[(0, 0)], pm[(0, 1)], pm[(1, 1)]);
    // m11 = -2 (a11 p11 + a21 p12) - margin, m22 = -2 (a12 p12 + a22 p22) - margin,
    // m12 = -(a11 p12 + a21 p22 + a12 p11 + a22 p12); coefficients on (a11, a12, a21, a22).
    let m11 = [-2.0 * p11, 0.0, -2.0 * p12, 0.0];
    let m22 = [0.0, -2.0 * p12, 0.0, -2.0 * p22];
    let m12 = [-p12, -p11, -p22, -p12];
    let combos: [([f64; 4], f64); 3] = [
        (std::array::from_fn(|i| m11[i] + m22[i]), -2.0 * margin),
        (std::array::from_fn(|i| m11[i] - m22[i]), 0.0),
        (std::array::from_fn(|i| 2.0 * m12[i]), 0.0),
    ];
    let mut rows = Vec::new();
    let mut b = Vec::new();
    for (coef, constant) in combos {
        // s = constant + coef . a = b - A z  =>  b = constant, A = -coef.
        let mut row = vec![0.0; n];
        for i in 0..4 {
            row[offset + i] = -coef[i];
        }
        rows.push(row);
        b.push(constant);
    }
    (rows, b)
}

/// The A-step: min ||Phi theta - y||^2 (+ a tiny ridge) over theta = (A_1, ..., A_K) row-major,
/// subject to A_k^T P + P A_k <= -margin I for every k. `gram` = Phi^T Phi (4K x 4K, given as
/// 4K rows of 4K) and `cross` = Phi^T y (4K, K >= 1); `margin` finite and > 0.
pub fn matrices_from_data(
    gram: &[Vec<f64>],
    cross: &[f64],
    lyapunov: &Matrix2<f64>,
    margin: f64,
) -> Result<Vec<Matrix2<f64>>, Error> {
    let n = cross.len();
    if n == 0 || !n.is_multiple_of(4) {
        return Err(Error::SizeMismatch {
            what: "A-step cross term Phi^T y (a positive multiple of 4 entries)",
            expected: 4 * (n / 4).max(1),
            found: n,
        });
    }
    if gram.len() != n {
        return Err(Error::SizeMismatch {
            what: "A-step Gram matrix rows",
            expected: n,
            found: gram.len(),
        });
    }
    if let Some(row) = gram.iter().find(|r| r.len() != n) {
        return Err(Error::SizeMismatch {
            what: "A-step Gram matrix columns",
            expected: n,
            found: row.len(),
        });
    }
    crate::error::check_positive("stability_margin", margin)?;
    if !lyapunov.iter().all(|v| v.is_finite()) {
        return Err(Error::NotFinite {
            what: "the Lyapunov matrix P",
        });
    }
    let k = n / 4;
    let trace: f64 = (0..n).map(|i| gram[i][i]).sum();
    let ridge = 1e-9 * trace / n as f64;
    let p: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| 2.0 * gram[i][j] + if i == j { 2.0 * ridge } else { 0.0 })
                .collect()
        })
        .collect();
    let q: Vec<f64> = cross.iter().map(|c| -2.0 * c).collect();
    let mut a = Vec::new();
    let mut b = Vec::new();
    for c in 0..k {
        let (rows, bs) = lmi_rows(lyapunov, 4 * c, n, margin);
        a.extend(rows);
        b.extend(bs);
    }
    let cones: Vec<_> = (0..k)
        .map(|_| SupportedConeT::SecondOrderConeT(3))
        .collect();
    let z = solve("A-step", &p, &q, &a, &b, &cones)?;
    Ok((0..k)
        .map(|c| Matrix2::new(z[4 * c], z[4 * c + 1], z[4 * c + 2], z[4 * c + 3]))
        .collect())
}

/// A common Lyapunov matrix for given A_k: max delta s.t. -(A_k^T P + P A_k) >= delta I,
/// P >= delta I, trace P = 1. Fails with [`Error::NoCommonLyapunov`] when the best delta is not
/// positive.
pub fn common_lyapunov(matrices: &[Matrix2<f64>]) -> Result<Matrix2<f64>, Error> {
    if let Some(index) = matrices
        .iter()
        .position(|a| !a.iter().all(|v| v.is_finite()))
    {
        return Err(Error::NonFiniteData {
            what: "matrix A_k",
            index,
        });
    }
    // z = (p11, p12, p22, delta); minimise -delta.
    let n = 4;
    let p = vec![vec![0.0; n]; n];
    let q = vec![0.0, 0.0, 0.0, -1.0];
    let mut a = vec![vec![1.0, 0.0, 1.0, 0.0]];
    let mut b = vec![1.0];
    let mut cones = vec![SupportedConeT::ZeroConeT(1)];
    // P - delta I >= 0.
    a.push(vec![-1.0, 0.0, -1.0, 2.0]);
    a.push(vec![-1.0, 0.0, 1.0, 0.0]);
    a.push(vec![0.0, -2.0, 0.0, 0.0]);
    b.extend([0.0, 0.0, 0.0]);
    cones.push(SupportedConeT::SecondOrderConeT(3));
    for am in matrices {
        // M = -(A^T P + P A) - delta I, linear in (p11, p12, p22) with A fixed.
        let (a11, a12, a21, a22) = (am[(0, 0)], am[(0, 1)], am[(1, 0)], am[(1, 1)]);
        let m11 = [-2.0 * a11, -2.0 * a21, 0.0];
        let m22 = [0.0, -2.0 * a12, -2.0 * a22];
        let m12 = [-a12, -(a11 + a22), -a21];
        let rows: [[f64; 4]; 3] = [
            [m11[0] + m22[0], m11[1] + m22[1], m11[2] + m22[2], -2.0],
            [m11[0] - m22[0], m11[1] - m22[1], m11[2] - m22[2], 0.0],
            [2.0 * m12[0], 2.0 * m12[1], 2.0 * m12[2], 0.0],
        ];
        for r in rows {
            a.push(r.iter().map(|v| -v).collect());
            b.push(0.0);
        }
        cones.push(SupportedConeT::SecondOrderConeT(3));
    }
    // Keep delta bounded: delta <= 1.
    a.push(vec![0.0, 0.0, 0.0, 1.0]);
    b.push(1.0);
    cones.push(SupportedConeT::NonnegativeConeT(1));
    let z = solve("common Lyapunov", &p, &q, &a, &b, &cones)?;
    if z[3] <= 1e-9 {
        return Err(Error::NoCommonLyapunov { margin: z[3] });
    }
    Ok(Matrix2::new(z[0], z[1], z[1], z[2]))
}
