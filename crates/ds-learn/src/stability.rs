//! The convex steps of LPV-DS learning (the P-step, the A-step, a common Lyapunov matrix), for a
//! state of dimension N. In 2-D they are solved with Clarabel's second-order cones (a 2x2 matrix M
//! is positive semi-definite exactly when (m11 + m22, m11 - m22, 2 m12) lies in the second-order
//! cone, so the LMIs need no SDP solver and no BLAS); that path is the one the 2-D results were
//! always computed with. In N-D (N >= 3) the LMIs are genuine semidefinite constraints: Clarabel's
//! PSD cones (`PSDTriangleConeT`), which need its `sdp` feature and so this crate's `sdp` feature
//! (BLAS/LAPACK from the system OpenBLAS); without it N >= 3 is [`Error::UnsupportedDimension`].
//! In 1-D an LMI is one linear inequality (a nonnegative cone).

use crate::Error;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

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

/// A matrix given by its rows, each a list of (column, value), in Clarabel's column-compressed
/// form, dropping exact zeros (the N-D problems: the P-step's rows are mostly zero).
fn csc_from_rows(cols: usize, rows: &[Vec<(usize, f64)>]) -> CscMatrix<f64> {
    let mut entries: Vec<(usize, usize, f64)> = rows
        .iter()
        .enumerate()
        .flat_map(|(i, row)| row.iter().map(move |&(j, v)| (j, i, v)))
        .filter(|&(_, _, v)| v != 0.0)
        .collect();
    entries.sort_by_key(|&(j, i, _)| (j, i));
    let mut counts = vec![0usize; cols];
    let mut rowval: Vec<usize> = Vec::with_capacity(entries.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(entries.len());
    let mut last = None;
    for &(j, i, v) in &entries {
        match nzval.last_mut() {
            // A repeated (row, column) is summed.
            Some(sum) if last == Some((j, i)) => *sum += v,
            _ => {
                rowval.push(i);
                nzval.push(v);
                counts[j] += 1;
                last = Some((j, i));
            }
        }
    }
    let mut colptr = Vec::with_capacity(cols + 1);
    colptr.push(0);
    for c in counts {
        colptr.push(colptr[colptr.len() - 1] + c);
    }
    CscMatrix::new(rows.len(), cols, colptr, rowval, nzval)
}

/// min 1/2 z^T P z + q^T z s.t. b - A z in cones, from dense P (upper triangle used) and A;
/// returns z.
fn solve(
    step: &'static str,
    p: &[Vec<f64>],
    q: &[f64],
    a: &[Vec<f64>],
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Vec<f64>, Error> {
    let n = q.len();
    // Clarabel is only given finite data: checked on the dense input, both triangles of P.
    let finite = |rows: &[Vec<f64>]| rows.iter().flatten().all(|v| v.is_finite());
    if !(finite(p) && finite(a)) {
        return Err(Error::Overflow { step });
    }
    solve_csc(
        step,
        &csc(n, n, p, true),
        q,
        &csc(b.len(), n, a, false),
        b,
        cones,
    )
}

/// [`solve`] with P (upper triangle) and A in column-compressed form.
fn solve_csc(
    step: &'static str,
    pm: &CscMatrix<f64>,
    q: &[f64],
    am: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Vec<f64>, Error> {
    // Clarabel is only given finite data (NaN or infinity there would be a wrong or no answer);
    // the dropped entries are exact zeros.
    if !pm
        .nzval
        .iter()
        .chain(&am.nzval)
        .chain(q)
        .chain(b)
        .all(|v| v.is_finite())
    {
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
    let mut solver =
        DefaultSolver::new(pm, q, am, b, cones, settings).map_err(|e| Error::Solver {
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

/// [`lyapunov_from_data`] in 2-D with a second-order cone (inputs checked by the caller).
fn lyapunov_from_data_2d(
    errors: &[Vector2<f64>],
    velocities: &[Vector2<f64>],
    margin: f64,
) -> Result<Matrix2<f64>, Error> {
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

/// [`matrices_from_data`] in 2-D with second-order cones (inputs checked by the caller).
fn matrices_from_data_2d(
    gram: &[Vec<f64>],
    cross: &[f64],
    lyapunov: &Matrix2<f64>,
    margin: f64,
) -> Result<Vec<Matrix2<f64>>, Error> {
    let n = cross.len();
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

/// [`common_lyapunov`] in 2-D with second-order cones (inputs checked by the caller).
fn common_lyapunov_2d(matrices: &[Matrix2<f64>]) -> Result<Matrix2<f64>, Error> {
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

/// The P-step: a Lyapunov matrix for the demonstrations (paper, Sec. "LPV-DS", the P-step of
/// docs/math.md "LPV-DS learning"). min sum_i t_i subject to t_i >= e_i^T P v_i / (||e_i|| ||v_i||)
/// (the normalised rate of V_L along the data), t_i >= 0, P >= margin I, trace P = 1 (the intended
/// constraint; docs/math.md, "LPV-DS learning", notes that the reference's `P >> 1e-3` means
/// something else). `errors` (x - x*) and `velocities` pair up (same length, at least one,
/// finite); `margin` lies in (0, 0.5). 2-D: second-order cones; N >= 3: a PSD cone (feature
/// `sdp`, else [`Error::UnsupportedDimension`]). The returned P is checked to be positive
/// definite after the solve ([`Error::NotDefinite`]).
pub fn lyapunov_from_data<const N: usize>(
    errors: &[SVector<f64, N>],
    velocities: &[SVector<f64, N>],
    margin: f64,
) -> Result<SMatrix<f64, N, N>, Error> {
    check_dimension::<N>()?;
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
    let p = if N == 2 {
        let two = |d: &[SVector<f64, N>]| -> Vec<Vector2<f64>> {
            d.iter().map(|e| Vector2::new(e[0], e[1])).collect()
        };
        let p = lyapunov_from_data_2d(&two(errors), &two(velocities), margin)?;
        SMatrix::from_fn(|i, j| p[(i, j)])
    } else {
        lyapunov_from_data_nd(errors, velocities, margin)?
    };
    check_definite("P-step", "P", 0, &p, 0.0)?;
    Ok(p)
}

/// [`lyapunov_from_data`] with a PSD cone (any N; inputs checked by the caller). The
/// constraint matrix is built sparse: each rate row has d + 1 entries of d + m columns.
fn lyapunov_from_data_nd<const N: usize>(
    errors: &[SVector<f64, N>],
    velocities: &[SVector<f64, N>],
    margin: f64,
) -> Result<SMatrix<f64, N, N>, Error> {
    let cone = matrix_cone(N)?;
    let basis = symmetric_basis::<N>();
    let (d, m) = (basis.len(), errors.len());
    // z = (P's coordinates in `basis`, t_1 .. t_m)
    let n = d + m;
    let mut q = vec![0.0; n];
    q[d..].iter_mut().for_each(|v| *v = 1.0 / m as f64);
    let mut a: Vec<Vec<(usize, f64)>> = Vec::with_capacity(1 + 2 * m + d);
    let mut b = Vec::with_capacity(1 + 2 * m + d);
    // Zero cone: trace P = 1.
    a.push(basis.iter().map(|e| e.trace()).enumerate().collect());
    b.push(1.0);
    // Nonnegative: t_i - rate_i >= 0 and t_i >= 0.
    for (i, (e, v)) in errors.iter().zip(velocities).enumerate() {
        let s = 1.0 / (e.norm() * v.norm()).max(1e-300);
        let mut row: Vec<(usize, f64)> = basis
            .iter()
            .enumerate()
            .map(|(j, basis_j)| (j, e.dot(&(basis_j * v)) * s))
            .collect();
        row.push((d + i, -1.0));
        a.push(row);
        b.push(0.0);
    }
    for i in 0..m {
        a.push(vec![(d + i, -1.0)]);
        b.push(0.0);
    }
    // PSD: P - margin I.
    let terms: Vec<(usize, SMatrix<f64, N, N>)> = basis.iter().copied().enumerate().collect();
    matrix_rows(&(-margin * SMatrix::identity()), &terms, &mut a, &mut b);
    let cones = [
        SupportedConeT::ZeroConeT(1),
        SupportedConeT::NonnegativeConeT(2 * m),
        cone,
    ];
    let pm = CscMatrix::zeros((n, n));
    let z = solve_csc("P-step", &pm, &q, &csc_from_rows(n, &a), &b, &cones)?;
    Ok(from_coordinates(&basis, &z))
}

/// The A-step (paper, Sec. "LPV-DS"): min ||Phi theta - y||^2 (+ a tiny ridge) over
/// theta = (A_1, ..., A_K), each A_k row-major, subject to A_k^T P + P A_k <= -margin I for every
/// k. `gram` = Phi^T Phi (N^2 K x N^2 K, given as N^2 K rows of N^2 K) and `cross` = Phi^T y
/// (N^2 K entries, K >= 1); `margin` finite and > 0. 2-D: second-order cones; N >= 3: PSD cones
/// (feature `sdp`, else [`Error::UnsupportedDimension`]). P must be positive definite, and every
/// returned M_k = -(A_k^T P + P A_k) is checked to be so after the solve ([`Error::NotDefinite`]).
pub fn matrices_from_data<const N: usize>(
    gram: &[Vec<f64>],
    cross: &[f64],
    lyapunov: &SMatrix<f64, N, N>,
    margin: f64,
) -> Result<Vec<SMatrix<f64, N, N>>, Error> {
    check_dimension::<N>()?;
    let (n, block) = (cross.len(), N * N);
    if n == 0 || !n.is_multiple_of(block) {
        return Err(Error::SizeMismatch {
            what: "A-step cross term Phi^T y (a positive multiple of N^2 entries)",
            expected: block * (n / block).max(1),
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
    // A certificate needs P > 0 as well as M_k > 0.
    check_definite("A-step", "the given P", 0, lyapunov, 0.0)?;
    let matrices = if N == 2 {
        let p = Matrix2::from_fn(|i, j| lyapunov[(i, j)]);
        let a = matrices_from_data_2d(gram, cross, &p, margin)?;
        a.iter()
            .map(|a| SMatrix::from_fn(|i, j| a[(i, j)]))
            .collect()
    } else {
        matrices_from_data_nd(gram, cross, lyapunov, margin)?
    };
    check_decrease("A-step", lyapunov, &matrices)?;
    Ok(matrices)
}

/// [`matrices_from_data`] with PSD cones (any N; inputs checked by the caller).
fn matrices_from_data_nd<const N: usize>(
    gram: &[Vec<f64>],
    cross: &[f64],
    lyapunov: &SMatrix<f64, N, N>,
    margin: f64,
) -> Result<Vec<SMatrix<f64, N, N>>, Error> {
    let (n, block) = (cross.len(), N * N);
    let k = n / block;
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
    let mut cones = Vec::with_capacity(k);
    let pm = 0.5 * (lyapunov + lyapunov.transpose());
    for c in 0..k {
        // M = -(A^T P + P A) - margin I, linear in the entries of A: the image of each unit
        // matrix E_rs (variable N^2 c + N r + s).
        let terms: Vec<(usize, SMatrix<f64, N, N>)> = (0..block)
            .map(|idx| {
                let mut e = SMatrix::<f64, N, N>::zeros();
                e[(idx / N, idx % N)] = 1.0;
                (block * c + idx, -(e.transpose() * pm + pm * e))
            })
            .collect();
        matrix_rows(&(-margin * SMatrix::identity()), &terms, &mut a, &mut b);
        cones.push(matrix_cone(N)?);
    }
    // The dense finiteness check of `solve` (P is given by the caller).
    if !p.iter().flatten().all(|v| v.is_finite()) {
        return Err(Error::Overflow { step: "A-step" });
    }
    let z = solve_csc(
        "A-step",
        &csc(n, n, &p, true),
        &q,
        &csc_from_rows(n, &a),
        &b,
        &cones,
    )?;
    Ok((0..k)
        .map(|c| SMatrix::from_fn(|r, s| z[block * c + N * r + s]))
        .collect())
}

/// [`common_lyapunov`] with PSD cones (any N; inputs checked by the caller): z = (P's
/// coordinates in the symmetric basis, delta), minimise -delta.
fn common_lyapunov_nd<const N: usize>(
    matrices: &[SMatrix<f64, N, N>],
) -> Result<SMatrix<f64, N, N>, Error> {
    let basis = symmetric_basis::<N>();
    let d = basis.len();
    let n = d + 1;
    let mut q = vec![0.0; n];
    q[d] = -1.0;
    let mut a: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut b = Vec::new();
    let mut cones = Vec::with_capacity(matrices.len() + 3);
    // Zero cone: trace P = 1.
    a.push(basis.iter().map(|e| e.trace()).enumerate().collect());
    b.push(1.0);
    cones.push(SupportedConeT::ZeroConeT(1));
    // P - delta I >= 0.
    let minus_identity = -SMatrix::<f64, N, N>::identity();
    let mut terms: Vec<(usize, SMatrix<f64, N, N>)> = basis.iter().copied().enumerate().collect();
    terms.push((d, minus_identity));
    matrix_rows(&SMatrix::zeros(), &terms, &mut a, &mut b);
    cones.push(matrix_cone(N)?);
    for am in matrices {
        // M = -(A^T P + P A) - delta I, linear in P with A fixed.
        let mut terms: Vec<(usize, SMatrix<f64, N, N>)> = basis
            .iter()
            .enumerate()
            .map(|(j, e)| (j, -(am.transpose() * e + e * am)))
            .collect();
        terms.push((d, minus_identity));
        matrix_rows(&SMatrix::zeros(), &terms, &mut a, &mut b);
        cones.push(matrix_cone(N)?);
    }
    // Keep delta bounded: delta <= 1.
    a.push(vec![(d, 1.0)]);
    b.push(1.0);
    cones.push(SupportedConeT::NonnegativeConeT(1));
    let pm = CscMatrix::zeros((n, n));
    let z = solve_csc(
        "common Lyapunov",
        &pm,
        &q,
        &csc_from_rows(n, &a),
        &b,
        &cones,
    )?;
    if z[d] <= 1e-9 {
        return Err(Error::NoCommonLyapunov { margin: z[d] });
    }
    Ok(from_coordinates(&basis, &z))
}

/// The basis E_j of the symmetric N x N matrices in the order of Clarabel's PSD triangle cone
/// (upper triangle, column by column): e_r e_r^T on the diagonal, e_r e_c^T + e_c e_r^T for
/// r < c, so that P = sum_j z_j E_j is symmetric by construction and z_j is the entry P_rc
/// (docs/math.md, "N-D: the P- and A-steps as semidefinite programs").
fn symmetric_basis<const N: usize>() -> Vec<SMatrix<f64, N, N>> {
    let mut basis = Vec::with_capacity(N * (N + 1) / 2);
    for c in 0..N {
        for r in 0..=c {
            let mut e = SMatrix::zeros();
            e[(r, c)] = 1.0;
            e[(c, r)] = 1.0;
            basis.push(e);
        }
    }
    basis
}

/// sum_j z_j E_j over the first `basis.len()` entries of z.
fn from_coordinates<const N: usize>(basis: &[SMatrix<f64, N, N>], z: &[f64]) -> SMatrix<f64, N, N> {
    basis
        .iter()
        .zip(z)
        .fold(SMatrix::zeros(), |p, (e, zj)| p + *zj * e)
}

/// The cone that states "this symmetric N x N matrix is positive semidefinite" on its svec
/// (N (N + 1) / 2 entries, [`matrix_rows`]): in 1-D one nonnegative entry; from 2-D Clarabel's
/// PSD triangle cone (feature `sdp`, else [`Error::UnsupportedDimension`]).
fn matrix_cone(n: usize) -> Result<SupportedConeT<f64>, Error> {
    match n {
        0 => Err(Error::UnsupportedDimension { found: 0 }),
        1 => Ok(SupportedConeT::NonnegativeConeT(1)),
        #[cfg(feature = "sdp")]
        _ => Ok(SupportedConeT::PSDTriangleConeT(n)),
        #[cfg(not(feature = "sdp"))]
        _ => Err(Error::UnsupportedDimension { found: n }),
    }
}

/// Appends the rows of s = svec(M(z)) = b - A z for the affine matrix function
/// M(z) = constant + sum_t z_(index_t) T_t (symmetric terms): svec stacks the upper triangle
/// column by column with the off-diagonal entries times sqrt 2, so that
/// <svec X, svec Y> = tr(X Y), the layout of Clarabel's PSD triangle cone (docs/math.md, "N-D:
/// the P- and A-steps as semidefinite programs"); in 1-D the one entry.
fn matrix_rows<const N: usize>(
    constant: &SMatrix<f64, N, N>,
    terms: &[(usize, SMatrix<f64, N, N>)],
    a: &mut Vec<Vec<(usize, f64)>>,
    b: &mut Vec<f64>,
) {
    let svec = |m: &SMatrix<f64, N, N>, r: usize, c: usize| {
        if r == c {
            m[(r, c)]
        } else {
            (m[(r, c)] + m[(c, r)]) * std::f64::consts::FRAC_1_SQRT_2
        }
    };
    for c in 0..N {
        for r in 0..=c {
            b.push(svec(constant, r, c));
            a.push(
                terms
                    .iter()
                    .map(|(index, t)| (*index, -svec(t, r, c)))
                    .filter(|&(_, v)| v != 0.0)
                    .collect(),
            );
        }
    }
}

/// A common Lyapunov matrix for given A_k (the certificate of an imported LPV-DS without P):
/// max delta s.t. -(A_k^T P + P A_k) >= delta I, P >= delta I, trace P = 1, delta <= 1. Fails
/// with [`Error::NoCommonLyapunov`] when the best delta is not positive. 2-D: second-order
/// cones; N >= 3: PSD cones (feature `sdp`, else [`Error::UnsupportedDimension`]). P and every
/// -(A_k^T P + P A_k) are checked to be positive definite after the solve ([`Error::NotDefinite`]).
pub fn common_lyapunov<const N: usize>(
    matrices: &[SMatrix<f64, N, N>],
) -> Result<SMatrix<f64, N, N>, Error> {
    check_dimension::<N>()?;
    if let Some(index) = matrices
        .iter()
        .position(|a| !a.iter().all(|v| v.is_finite()))
    {
        return Err(Error::NonFiniteData {
            what: "matrix A_k",
            index,
        });
    }
    let p = if N == 2 {
        let two: Vec<Matrix2<f64>> = matrices
            .iter()
            .map(|a| Matrix2::from_fn(|i, j| a[(i, j)]))
            .collect();
        let p = common_lyapunov_2d(&two)?;
        SMatrix::from_fn(|i, j| p[(i, j)])
    } else {
        common_lyapunov_nd(matrices)?
    };
    check_definite("common Lyapunov", "P", 0, &p, 0.0)?;
    check_decrease("common Lyapunov", &p, matrices)?;
    Ok(p)
}

/// 1 to [`crate::MAX_DIMENSION`] dimensions, else [`Error::UnsupportedDimension`] (N >= 3
/// without the `sdp` feature is refused where the PSD cone is built, after the input checks).
pub(crate) fn check_dimension<const N: usize>() -> Result<(), Error> {
    if N == 0 || N > crate::MAX_DIMENSION {
        Err(Error::UnsupportedDimension { found: N })
    } else {
        Ok(())
    }
}

/// The check after every solve (the solver's status is not trusted): the symmetric part of `m`
/// is positive definite with its smallest computed eigenvalue above the rounding floor
/// 64 N eps max(||m||_F, `formed`), else [`Error::NotDefinite`]; returns that eigenvalue.
/// A backward-stable symmetric eigensolver errs by a small multiple of N eps ||m||, and `formed`
/// bounds the scale of the rounding in forming `m` (2 ||A||_F ||P||_F for A^T P + P A; 0 for a
/// matrix taken as stored), so a positive result is positive in exact arithmetic too
/// (docs/math.md, "LPV-DS learning").
fn check_definite<const N: usize>(
    step: &'static str,
    what: &'static str,
    index: usize,
    m: &SMatrix<f64, N, N>,
    formed: f64,
) -> Result<f64, Error> {
    let sym = 0.5 * (m + m.transpose());
    let floor = 64.0 * N as f64 * f64::EPSILON * sym.norm().max(formed);
    let min_eigenvalue = nalgebra::DMatrix::from_fn(N, N, |i, j| sym[(i, j)])
        .symmetric_eigenvalues()
        .min();
    // Written so that a NaN eigenvalue fails too.
    if min_eigenvalue > floor {
        Ok(min_eigenvalue)
    } else {
        Err(Error::NotDefinite {
            step,
            what,
            index,
            min_eigenvalue,
            floor,
        })
    }
}

/// [`check_definite`] for every M_k = -(A_k^T P + P A_k) (P symmetrised): V_L = e^T P e then
/// decreases strictly along every convex combination of the A_k (docs/math.md, "LPV-DS
/// learning").
fn check_decrease<const N: usize>(
    step: &'static str,
    lyapunov: &SMatrix<f64, N, N>,
    matrices: &[SMatrix<f64, N, N>],
) -> Result<(), Error> {
    let p = 0.5 * (lyapunov + lyapunov.transpose());
    for (k, a) in matrices.iter().enumerate() {
        let m = -(a.transpose() * p + p * a);
        let formed = 2.0 * a.norm() * p.norm();
        check_definite(step, "-(A_k^T P + P A_k) of component", k, &m, formed)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The check after the solve on matrices with known spectra; and (feature `sdp`) the PSD-cone
    //! formulation against the second-order-cone one on 2-D problems: the same convex programs,
    //! so the same optima up to the solver's tolerance (an independent check of the svec scaling
    //! and the symmetric basis).
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn the_check_after_the_solve_refuses_what_is_not_strictly_definite() {
        // Q diag(l) Q^T with a rotation Q: the spectrum is known exactly.
        let q = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let with = |l: [f64; 3]| q * Matrix3::from_diagonal(&l.into()) * q.transpose();
        let min = check_definite("t", "M", 0, &with([2.0, 1.0, 0.5]), 0.0).unwrap();
        assert!((min - 0.5).abs() < 1e-12);
        for (l, formed) in [
            ([2.0, 1.0, -1e-6], 0.0), // indefinite
            ([2.0, 1.0, 0.0], 0.0),   // semidefinite only
            ([2.0, 1.0, 1e-15], 0.0), // below the rounding floor of ||M|| ~ 2
            ([2.0, 1.0, 1e-9], 1e9),  // above that floor, below the floor of how M was formed
            ([2.0, f64::NAN, 1.0], 0.0),
        ] {
            assert!(
                matches!(
                    check_definite("t", "M", 3, &with(l), formed),
                    Err(Error::NotDefinite { index: 3, .. })
                ),
                "{l:?}"
            );
        }
        // A_k whose M_k is indefinite for P = I (A + A^T has an eigenvalue 0.2 > 0).
        let a = [
            -Matrix3::identity(),
            Matrix3::new(-1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, -1.0),
        ];
        assert!(matches!(
            check_decrease("A-step", &Matrix3::identity(), &a),
            Err(Error::NotDefinite { index: 1, .. })
        ));
        assert!(check_decrease("A-step", &Matrix3::identity(), &a[..1]).is_ok());
    }

    #[cfg(feature = "sdp")]
    fn spiral_data() -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let a = Matrix2::new(-1.0, 3.0, -0.5, -1.0);
        let mut e = Vec::new();
        let mut v = Vec::new();
        for k in 0..40 {
            let t = k as f64 * 0.4;
            let x = Vector2::new(t.cos(), 0.5 * t.sin()) * (1.0 + 0.1 * k as f64);
            e.push(x);
            v.push(a * x);
        }
        (e, v)
    }

    #[cfg(feature = "sdp")]
    #[test]
    fn psd_cones_agree_with_second_order_cones_in_2d() {
        let (e, v) = spiral_data();
        let p2 = lyapunov_from_data_2d(&e, &v, 0.01).unwrap();
        let pn = lyapunov_from_data_nd(&e, &v, 0.01).unwrap();
        // The P-step's optimum need not be unique: compare the objective, and P's feasibility.
        let objective = |p: &Matrix2<f64>| -> f64 {
            e.iter()
                .zip(&v)
                .map(|(e, v)| (e.dot(&(p * v)) / (e.norm() * v.norm())).max(0.0))
                .sum::<f64>()
                / e.len() as f64
        };
        assert!((objective(&p2) - objective(&pn)).abs() < 1e-6);
        assert!((pn.trace() - 1.0).abs() < 1e-7);
        assert!(pn.symmetric_eigenvalues().min() > 0.01 - 1e-7);
        // The A-step has a unique optimum (strictly convex with the ridge).
        let gram: Vec<Vec<f64>> = (0..8)
            .map(|i| {
                (0..8)
                    .map(|j| {
                        if i == j {
                            2.0 + (i % 4) as f64
                        } else if (i + j) % 5 == 0 {
                            0.3
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        let cross: Vec<f64> = (0..8)
            .map(|i| [4.0, -1.0, 1.0, 3.0][i % 4] * (1.0 + i as f64))
            .collect();
        let p = Matrix2::new(0.6, 0.1, 0.1, 0.4);
        let a2 = matrices_from_data_2d(&gram, &cross, &p, 0.03).unwrap();
        let an = matrices_from_data_nd(&gram, &cross, &p, 0.03).unwrap();
        for (x, y) in a2.iter().zip(&an) {
            assert!((x - y).amax() < 1e-5, "{x} vs {y}");
        }
        let q2 = common_lyapunov_2d(&a2).unwrap();
        let qn = common_lyapunov_nd(&a2).unwrap();
        let rate = |q: &Matrix2<f64>| {
            a2.iter()
                .map(|a| (-(a.transpose() * q + q * a)).symmetric_eigenvalues().min())
                .fold(q.symmetric_eigenvalues().min(), f64::min)
        };
        assert!((rate(&q2) - rate(&qn)).abs() < 1e-6);
    }

    #[cfg(feature = "sdp")]
    #[test]
    fn a_3d_common_lyapunov_matrix_certifies_its_matrices() {
        let a = [
            Matrix3::new(-1.0, 2.0, 0.0, -2.0, -1.0, 0.0, 0.0, 0.0, -0.5),
            Matrix3::new(-0.5, 0.0, 1.0, 0.0, -2.0, 0.0, -1.0, 0.0, -1.0),
        ];
        let p = common_lyapunov(&a).unwrap();
        assert!(p.symmetric_eigenvalues().min() > 0.0);
        for a in &a {
            assert!((-(a.transpose() * p + p * a)).symmetric_eigenvalues().min() > 0.0);
        }
        // A matrix with an unstable direction has none.
        let unstable = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, -1.0);
        assert!(matches!(
            common_lyapunov(&[unstable]),
            Err(Error::NoCommonLyapunov { .. })
        ));
    }
}
