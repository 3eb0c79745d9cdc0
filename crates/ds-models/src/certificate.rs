//! The quadratic exponential-stability certificate of Eq. (stability).

use crate::{check_finite_matrix, DynamicalSystem, Error};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use std::sync::Arc;

/// A Lyapunov function V_L that is not a quadratic form, e.g. the input-convex network of a
/// Neural ODE (paper, Sec. "Neural ODE"). Implementors promise V_L(x*) = 0, V_L > 0 elsewhere,
/// and that the sublevel sets {V_L <= l} are star-shaped about x* (true for a convex V_L).
pub trait LyapunovFunction<const N: usize>: Send + Sync + std::fmt::Debug {
    /// V_L(x) and grad V_L(x).
    fn value_and_gradient(&self, x: &SVector<f64, N>) -> (f64, SVector<f64, N>);
    /// V_L(x) alone; the default takes it from [`LyapunovFunction::value_and_gradient`].
    /// Override where the value is cheaper than the gradient (the minimum search's early stop
    /// reads V_L at every few grid points).
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        self.value_and_gradient(x).0
    }
    /// A lower bound (as tight as the implementor can make it) of min V_L on the sphere
    /// ||x - x*|| = radius. Called once per value-function construction, so it may be slow.
    fn sphere_minimum(&self, radius: f64) -> f64;
}

/// The form of V_L.
#[derive(Clone, Debug)]
enum Form<const N: usize> {
    /// (x - x*)^T P (x - x*), with c2 = lambda_max(P).
    Quadratic {
        lyapunov_matrix: SMatrix<f64, N, N>,
        c2: f64,
    },
    /// A general V_L (no quadratic upper bound is known).
    Learned(Arc<dyn LyapunovFunction<N>>),
}

/// An exponential-stability certificate: a Lyapunov function V_L with decay rate alpha_L,
/// V_L_dot <= -alpha_L V_L, and c1 ||x - x*||^2 <= V_L (paper, Eq. stability).
///
/// Two forms. Quadratic, V_L(x) = (x - x*)^T P (x - x*), with c1 = lambda_min(P) and the upper
/// bound V_L <= c2 ||x - x*||^2, c2 = lambda_max(P): built by [`StabilityCertificate::new`]
/// (validates P and alpha_L) or [`StabilityCertificate::for_linear`] (solves the Lyapunov
/// equation). Learned, a general [`LyapunovFunction`] (the ICNN V_L of a Neural ODE), built by
/// [`StabilityCertificate::learned`]; it has no c2. A DS that carries a certificate has checked
/// that it holds for its own f (or holds it by construction).
#[derive(Clone, Debug)]
pub struct StabilityCertificate<const N: usize> {
    attractor: SVector<f64, N>,
    form: Form<N>,
    decay_rate: f64,
    c1: f64,
}

impl<const N: usize> PartialEq for StabilityCertificate<N> {
    fn eq(&self, other: &Self) -> bool {
        let same_form = match (&self.form, &other.form) {
            (
                Form::Quadratic {
                    lyapunov_matrix: a, ..
                },
                Form::Quadratic {
                    lyapunov_matrix: b, ..
                },
            ) => a == b,
            (Form::Learned(a), Form::Learned(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        same_form
            && self.attractor == other.attractor
            && self.decay_rate == other.decay_rate
            && self.c1 == other.c1
    }
}

/// Relative tolerance of the symmetry check of P.
const SYMMETRY_TOL: f64 = 1e-9;

pub(crate) fn to_dynamic<const N: usize>(m: &SMatrix<f64, N, N>) -> DMatrix<f64> {
    DMatrix::from_iterator(N, N, m.iter().copied())
}

/// Eigenvalues of a symmetric matrix (construction-time only: allocates).
pub(crate) fn symmetric_eigenvalues<const N: usize>(m: &SMatrix<f64, N, N>) -> DVector<f64> {
    to_dynamic(m).symmetric_eigenvalues()
}

impl<const N: usize> StabilityCertificate<N> {
    /// A certificate from P (symmetric positive definite) and alpha_L > 0. This validates the
    /// numbers only; whether it holds for a DS is checked by that DS's constructor
    /// (e.g. [`crate::LinearDs::with_certificate`]) or by [`StabilityCertificate::check_samples`].
    pub fn new(
        attractor: SVector<f64, N>,
        lyapunov_matrix: SMatrix<f64, N, N>,
        decay_rate: f64,
    ) -> Result<Self, Error> {
        check_finite_matrix("attractor", &attractor)?;
        check_finite_matrix("Lyapunov matrix P", &lyapunov_matrix)?;
        if !decay_rate.is_finite() {
            return Err(Error::NotFinite {
                what: "decay rate alpha_L",
            });
        }
        if decay_rate <= 0.0 {
            return Err(Error::NotPositive {
                what: "decay rate alpha_L",
                value: decay_rate,
            });
        }
        let asymmetry = (lyapunov_matrix - lyapunov_matrix.transpose()).amax();
        if asymmetry > SYMMETRY_TOL * lyapunov_matrix.amax().max(1.0) {
            return Err(Error::NotSymmetric {
                what: "Lyapunov matrix P",
                asymmetry,
            });
        }
        let p = 0.5 * (lyapunov_matrix + lyapunov_matrix.transpose());
        let eig = symmetric_eigenvalues(&p);
        let (c1, c2) = (eig.min(), eig.max());
        if c1 <= 0.0 {
            return Err(Error::NotPositiveDefinite {
                what: "Lyapunov matrix P",
                min_eigenvalue: c1,
            });
        }
        Ok(Self {
            attractor,
            form: Form::Quadratic {
                lyapunov_matrix: p,
                c2,
            },
            decay_rate,
            c1,
        })
    }

    /// A certificate with a general Lyapunov function (paper, Sec. "Neural ODE": the ICNN V_L).
    /// `c1 > 0` must satisfy V_L(x) >= c1 ||x - x*||^2 everywhere (for the construction
    /// V_L = sigma(g(x) - g(x*)) + eps ||x - x*||^2 it is eps). This validates the numbers; the DS
    /// that carries it guarantees the decrease condition.
    pub fn learned(
        attractor: SVector<f64, N>,
        function: Arc<dyn LyapunovFunction<N>>,
        decay_rate: f64,
        c1: f64,
    ) -> Result<Self, Error> {
        check_finite_matrix("attractor", &attractor)?;
        crate::check_positive(&[
            ("decay rate alpha_L", decay_rate),
            ("quadratic bound c1", c1),
        ])?;
        Ok(Self {
            attractor,
            form: Form::Learned(function),
            decay_rate,
            c1,
        })
    }

    /// The certificate of x_dot = A (x - x*) from the Lyapunov equation A^T P + P A = -Q
    /// (Q symmetric positive definite), with the tightest rate for that P:
    /// alpha_L = lambda_min(P^{-1/2} Q P^{-1/2}), since V_L_dot = -e^T Q e <= -alpha_L e^T P e.
    ///
    /// A is Hurwitz exactly when the solution P is positive definite (Lyapunov's theorem), so an
    /// unstable A is rejected here with [`Error::UnstableSystem`].
    pub fn for_linear(
        a: &SMatrix<f64, N, N>,
        attractor: SVector<f64, N>,
        q: &SMatrix<f64, N, N>,
    ) -> Result<Self, Error> {
        check_finite_matrix("system matrix A", a)?;
        check_finite_matrix("attractor", &attractor)?;
        check_finite_matrix("Lyapunov weight Q", q)?;
        let q_eig = symmetric_eigenvalues(&(0.5 * (q + q.transpose())));
        if (q - q.transpose()).amax() > SYMMETRY_TOL * q.amax().max(1.0) {
            return Err(Error::NotSymmetric {
                what: "Lyapunov weight Q",
                asymmetry: (q - q.transpose()).amax(),
            });
        }
        if q_eig.min() <= 0.0 {
            return Err(Error::NotPositiveDefinite {
                what: "Lyapunov weight Q",
                min_eigenvalue: q_eig.min(),
            });
        }
        let max_real_part = max_real_eigenvalue(a);
        check_hurwitz(a, max_real_part)?;
        let p = solve_lyapunov(a, q)?;
        if p.iter().any(|v| !v.is_finite()) {
            return Err(Error::IllConditionedLyapunov {
                max_real_part,
                defect: "overflows",
            });
        }
        let eig = symmetric_eigenvalues(&p);
        if eig.min() <= 0.0 {
            // Lyapunov's theorem gives P > 0 for a Hurwitz A: this is rounding, not instability.
            return Err(Error::IllConditionedLyapunov {
                max_real_part,
                defect: "is not positive definite after rounding",
            });
        }
        // alpha = lambda_min(L^-1 Q L^-T) with P = L L^T.
        let pd = to_dynamic(&p);
        let chol = pd.cholesky().ok_or(Error::NotPositiveDefinite {
            what: "Lyapunov matrix P",
            min_eigenvalue: eig.min(),
        })?;
        let l = chol.l();
        let l_inv = l
            .clone()
            .try_inverse()
            .ok_or(Error::SingularLyapunovEquation)?;
        let m = &l_inv * to_dynamic(q) * l_inv.transpose();
        let m = 0.5 * (&m + m.transpose());
        let decay_rate = m.symmetric_eigenvalues().min();
        Self::new(attractor, p, decay_rate)
    }

    /// Checks the certificate against a linear DS x_dot = A (x - x*): the matrix
    /// A^T P + P A + alpha_L P must be negative semi-definite (to a relative 1e-9).
    /// A learned certificate is checked with [`StabilityCertificate::check_samples`] instead and
    /// fails here with [`Error::NotQuadratic`].
    pub fn check_linear(&self, a: &SMatrix<f64, N, N>) -> Result<(), Error> {
        let Form::Quadratic {
            lyapunov_matrix: p,
            c2,
        } = &self.form
        else {
            return Err(Error::NotQuadratic);
        };
        let m = a.transpose() * p + p * a + self.decay_rate * p;
        let worst = symmetric_eigenvalues(&(0.5 * (m + m.transpose()))).max();
        if worst > 1e-9 * c2 * (1.0 + a.amax()) {
            return Err(Error::CertificateViolated { worst });
        }
        Ok(())
    }

    /// Checks the decrease condition grad V_L . f <= -alpha_L V_L at the given states, for a DS
    /// with no closed-form check (relative tolerance 1e-9 of ||grad V_L|| ||f||).
    pub fn check_samples<D: DynamicalSystem<N> + ?Sized>(
        &self,
        ds: &D,
        states: &[SVector<f64, N>],
    ) -> Result<(), Error> {
        let mut worst = f64::NEG_INFINITY;
        for x in states {
            let f = ds.velocity(x);
            let (v, g) = self.lyapunov_and_gradient(x);
            let excess = g.dot(&f) + self.decay_rate * v;
            if !excess.is_finite() {
                return Err(Error::NotFinite {
                    what: "velocity at a checked state",
                });
            }
            if excess > 1e-9 * g.norm() * f.norm() {
                worst = worst.max(excess);
            }
        }
        if worst > f64::NEG_INFINITY {
            return Err(Error::CertificateViolated { worst });
        }
        Ok(())
    }

    /// A quadratic certificate V_L(x) = (x - x*)^T P (x - x*) for a DS without a closed-form
    /// check (a new nonlinear DS). With r = min over the sampled states x != x* of
    /// -grad V_L(x) . f(x) / V_L(x) (Eq. stability), the certificate's rate is
    /// alpha_L = [`SAMPLED_RATE_FRACTION`] r: the horizon T(x) = ln(V_L(x) / l) / alpha_L of a
    /// rollout value shrinks as alpha_L grows, so a rate above the true one between the samples
    /// would end rollouts early (a false-safe risk); half the sampled rate leaves that margin
    /// (docs/math.md, "Jacobians of a new DS"). P = I gives V_L = ||x - x*||^2. `velocity` is
    /// the DS's f, so that the certificate can be built before the DS that carries it.
    ///
    /// Like [`StabilityCertificate::check_samples`], the decrease is checked at the states only,
    /// not proven between them: sample the region the DS is used in densely
    /// ([`crate::sample_grid`]). Errors: P as [`StabilityCertificate::new`];
    /// [`Error::CertificateViolated`] (worst: the largest grad V_L . f / V_L) where V_L does not
    /// decrease at some state; [`Error::NotFinite`] for a non-finite f; [`Error::NoSamples`]
    /// when no state differs from x*.
    pub fn quadratic_from_samples(
        attractor: SVector<f64, N>,
        lyapunov_matrix: SMatrix<f64, N, N>,
        velocity: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
        states: &[SVector<f64, N>],
    ) -> Result<Self, Error> {
        // Validates P and the attractor (the rate is replaced below).
        Self::new(attractor, lyapunov_matrix, 1.0)?.with_sampled_rate(velocity, states)
    }

    /// [`StabilityCertificate::quadratic_from_samples`] for a general V_L (e.g. a learned
    /// network, or a hand-written non-quadratic one): the certificate of
    /// [`StabilityCertificate::learned`] with `c1` (V_L(x) >= c1 ||x - x*||^2 everywhere, the
    /// caller's promise) and alpha_L = [`SAMPLED_RATE_FRACTION`] times the smallest sampled
    /// -grad V_L . f / V_L. Errors as [`StabilityCertificate::learned`] and
    /// [`StabilityCertificate::quadratic_from_samples`].
    pub fn learned_from_samples(
        attractor: SVector<f64, N>,
        function: Arc<dyn LyapunovFunction<N>>,
        c1: f64,
        velocity: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
        states: &[SVector<f64, N>],
    ) -> Result<Self, Error> {
        Self::learned(attractor, function, 1.0, c1)?.with_sampled_rate(velocity, states)
    }

    /// This certificate with alpha_L = [`SAMPLED_RATE_FRACTION`] min over the states x != x*
    /// (V_L(x) > 0) of -grad V_L(x) . f(x) / V_L(x).
    fn with_sampled_rate(
        self,
        velocity: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
        states: &[SVector<f64, N>],
    ) -> Result<Self, Error> {
        let mut rate = f64::INFINITY;
        for x in states {
            let (v, g) = self.lyapunov_and_gradient(x);
            if !v.is_finite() || g.iter().any(|c| !c.is_finite()) {
                return Err(Error::NotFinite {
                    what: "Lyapunov function at a sampled state",
                });
            }
            if v <= 0.0 {
                continue; // x = x*
            }
            let f = velocity(x);
            let ratio = -g.dot(&f) / v;
            if !ratio.is_finite() {
                return Err(Error::NotFinite {
                    what: "velocity at a sampled state",
                });
            }
            rate = rate.min(ratio);
        }
        if rate == f64::INFINITY {
            return Err(Error::NoSamples);
        }
        if rate <= 0.0 {
            return Err(Error::CertificateViolated { worst: -rate });
        }
        Ok(Self {
            decay_rate: SAMPLED_RATE_FRACTION * rate,
            ..self
        })
    }

    /// V_L(x); (x - x*)^T P (x - x*) for the quadratic form.
    #[inline]
    pub fn lyapunov(&self, x: &SVector<f64, N>) -> f64 {
        match &self.form {
            Form::Quadratic {
                lyapunov_matrix, ..
            } => {
                let e = x - self.attractor;
                e.dot(&(lyapunov_matrix * e))
            }
            Form::Learned(function) => function.value(x),
        }
    }

    /// grad V_L(x); 2 P (x - x*) for the quadratic form.
    #[inline]
    pub fn lyapunov_gradient(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.lyapunov_and_gradient(x).1
    }

    /// V_L(x) and grad V_L(x) in one pass.
    #[inline]
    pub fn lyapunov_and_gradient(&self, x: &SVector<f64, N>) -> (f64, SVector<f64, N>) {
        match &self.form {
            Form::Quadratic {
                lyapunov_matrix, ..
            } => {
                let pe = lyapunov_matrix * (x - self.attractor);
                ((x - self.attractor).dot(&pe), 2.0 * pe)
            }
            Form::Learned(function) => function.value_and_gradient(x),
        }
    }

    /// The level l of the terminal sublevel set {V_L <= l}, which lies inside the ball
    /// ||x - x*|| <= eta (Assumption 2 and docs/math.md, "Horizon"): c1 eta^2 for the quadratic form,
    /// and for a learned V_L the minimum of V_L on the eta-sphere (a sublevel set of a V_L that
    /// is star-shaped about x* and below that minimum cannot reach the sphere), never below
    /// c1 eta^2. May be slow for a learned V_L: call it once per value function.
    pub fn terminal_level(&self, eta: f64) -> f64 {
        let quadratic = self.c1 * eta * eta;
        match &self.form {
            Form::Quadratic { .. } => quadratic,
            // Lowered by a relative 1e-9 for the rounding of V_L itself.
            Form::Learned(function) => function.sphere_minimum(eta).max(quadratic * (1.0 - 1e-9)),
        }
    }

    /// x*, the centre of V_L.
    pub fn attractor(&self) -> &SVector<f64, N> {
        &self.attractor
    }

    /// P, for the quadratic form; `None` for a learned V_L.
    pub fn lyapunov_matrix(&self) -> Option<&SMatrix<f64, N, N>> {
        match &self.form {
            Form::Quadratic {
                lyapunov_matrix, ..
            } => Some(lyapunov_matrix),
            Form::Learned(_) => None,
        }
    }

    /// alpha_L, the certified decay rate of V_L (1/s): V_L_dot <= -alpha_L V_L.
    pub fn decay_rate(&self) -> f64 {
        self.decay_rate
    }

    /// c1 with V_L >= c1 ||x - x*||^2: lambda_min(P) for the quadratic form.
    pub fn c1(&self) -> f64 {
        self.c1
    }

    /// c2 = lambda_max(P) with V_L <= c2 ||x - x*||^2, for the quadratic form; `None` for a learned
    /// V_L (so the paper's Eq. (tfin), which needs c2, is unavailable for it).
    pub fn c2(&self) -> Option<f64> {
        match &self.form {
            Form::Quadratic { c2, .. } => Some(*c2),
            Form::Learned(_) => None,
        }
    }
}

/// A must be Hurwitz with a margin that survives rounding at its scale: an eigenvalue with
/// non-negative real part is [`Error::UnstableSystem`]; a negative one within 1e-12 ||A||_max of
/// the imaginary axis (e.g. [[-1, 1e200], [0, -1]], whose eigenvalues cannot be told from 0 at
/// that scale) is [`Error::IllConditionedLyapunov`], not "unstable".
pub(crate) fn check_hurwitz<const N: usize>(
    a: &SMatrix<f64, N, N>,
    max_real_part: f64,
) -> Result<(), Error> {
    // NaN (an eigen-solver failure) counts as unstable too.
    if max_real_part.is_nan() || max_real_part >= 0.0 {
        return Err(Error::UnstableSystem { max_real_part });
    }
    if max_real_part >= -1e-12 * a.amax().max(1.0) {
        return Err(Error::IllConditionedLyapunov {
            max_real_part,
            defect: "cannot be computed: the eigenvalues are within rounding of the imaginary axis at the scale of A",
        });
    }
    Ok(())
}

/// The largest real part of the eigenvalues of A (construction-time only).
pub(crate) fn max_real_eigenvalue<const N: usize>(a: &SMatrix<f64, N, N>) -> f64 {
    to_dynamic(a)
        .complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Solves A^T P + P A = -Q by vectorisation: (I kron A^T + A^T kron I) vec(P) = -vec(Q).
fn solve_lyapunov<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, Error> {
    let at = to_dynamic(&a.transpose());
    let eye = DMatrix::<f64>::identity(N, N);
    let k = eye.kronecker(&at) + at.kronecker(&eye);
    let rhs = -DVector::from_iterator(N * N, q.iter().copied());
    let vec_p = k.lu().solve(&rhs).ok_or(Error::SingularLyapunovEquation)?;
    let p = SMatrix::<f64, N, N>::from_iterator(vec_p.iter().copied());
    Ok(0.5 * (p + p.transpose()))
}

/// The fraction of the smallest sampled decay rate that
/// [`StabilityCertificate::quadratic_from_samples`] certifies (a margin for the states between
/// the samples).
pub const SAMPLED_RATE_FRACTION: f64 = 0.5;

/// The most states [`sample_grid`] makes (2^20).
pub const MAX_SAMPLE_STATES: usize = 1 << 20;

/// The per_axis^N states of a regular grid over the box centre +- half_width (both ends included
/// on every axis), for [`StabilityCertificate::quadratic_from_samples`] and
/// [`StabilityCertificate::check_samples`]. `half_width` finite and > 0, `per_axis` >= 2 and
/// per_axis^N <= [`MAX_SAMPLE_STATES`] ([`Error::TooManySamples`]). Construction-time only:
/// allocates.
pub fn sample_grid<const N: usize>(
    centre: &SVector<f64, N>,
    half_width: f64,
    per_axis: usize,
) -> Result<Vec<SVector<f64, N>>, Error> {
    check_finite_matrix("grid centre", centre)?;
    crate::check_positive(&[("grid half width", half_width)])?;
    let too_many = Error::TooManySamples {
        per_axis,
        dimension: N,
        limit: MAX_SAMPLE_STATES,
    };
    if per_axis < 2 {
        return Err(Error::NotPositive {
            what: "grid states per axis beyond one",
            value: per_axis as f64 - 1.0,
        });
    }
    let count = (0..N).try_fold(1usize, |n, _| {
        n.checked_mul(per_axis).filter(|&n| n <= MAX_SAMPLE_STATES)
    });
    let Some(count) = count else {
        return Err(too_many);
    };
    let spacing = 2.0 * half_width / (per_axis - 1) as f64;
    Ok((0..count)
        .map(|index| {
            let mut rest = index;
            SVector::<f64, N>::from_fn(|i, _| {
                let k = rest % per_axis;
                rest /= per_axis;
                centre[i] - half_width + spacing * k as f64
            })
        })
        .collect())
}
