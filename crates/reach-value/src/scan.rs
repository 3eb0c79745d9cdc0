//! The shared machinery of every rollout-minimum value function: candidate minimisers found on a
//! dense time grid and refined by bracketing, the documented tie-breaks, and the exact gradient
//! (docs/math.md, "Gradient of V").

use crate::search::Search;
use crate::{Error, HorizonTime, Minimiser, MinimiserKind, ValueSample};
use ds_models::all_finite;
use nalgebra::{SMatrix, SVector};

/// An interior minimiser is a *kink* (a V-shaped minimum, e.g. a rollout through the centre of a
/// ball) when |grad h . f| exceeds this fraction of ||grad h|| ||f|| at the refined minimiser: at a
/// smooth minimum the rate of h along the path vanishes.
pub(crate) const KINK_THRESHOLD: f64 = 1e-6;

/// Below this fraction of ||grad h|| the component of grad h across the path is "exactly head-on"
/// and the fixed perpendicular is used instead.
const HEAD_ON_THRESHOLD: f64 = 1e-9;

/// One local minimiser of tau -> h(phi_tau(x)).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Candidate<const N: usize> {
    pub time: f64,
    pub value: f64,
    /// grad h at phi_tau(x).
    pub grad_h: SVector<f64, N>,
    /// f at phi_tau(x).
    pub velocity: SVector<f64, N>,
    /// d phi_tau / dx.
    pub sensitivity: SMatrix<f64, N, N>,
    pub kind: MinimiserKind,
}

impl<const N: usize> Candidate<N> {
    /// Every number that enters V and grad V must be finite (docs/math.md, "Non-finite values").
    pub fn check(&self) -> Result<(), Error> {
        let finite = self.time.is_finite()
            && self.value.is_finite()
            && all_finite(&self.grad_h)
            && all_finite(&self.velocity)
            && all_finite(&self.sensitivity);
        if finite {
            Ok(())
        } else {
            Err(Error::NotFinite {
                what: "h, grad h, f or d phi / dx at the minimiser",
            })
        }
    }
}

/// Keeps the lowest candidate.
///
/// Tie-break (documented on [`crate::ValueFunction`]): candidates within `tie_tolerance` of the
/// lowest are a tie, and the earliest one along the rollout wins.
pub(crate) struct Tracker<const N: usize> {
    best: Option<Candidate<N>>,
    tie: bool,
    tie_tolerance: f64,
}

impl<const N: usize> Tracker<N> {
    pub fn new(tie_tolerance: f64) -> Self {
        Self {
            best: None,
            tie: false,
            tie_tolerance,
        }
    }

    /// Candidates may come in any time order (the search locates a bracket's minimiser before it
    /// refines the intervals before it); among tied candidates the earliest is kept.
    pub fn offer(&mut self, c: Candidate<N>) {
        match &self.best {
            None => self.best = Some(c),
            Some(b) => {
                if c.value < b.value - self.tie_tolerance {
                    self.best = Some(c);
                    self.tie = false;
                } else if c.value <= b.value + self.tie_tolerance {
                    self.tie = true;
                    if c.time < b.time {
                        self.best = Some(c);
                    }
                }
            }
        }
    }

    /// The lowest candidate value so far (+infinity before the first).
    pub fn best_value(&self) -> f64 {
        self.best.as_ref().map_or(f64::INFINITY, |b| b.value)
    }

    /// V, grad V and the minimiser from the best candidate, the horizon, the cap h_eta and what
    /// the search could not resolve (docs/math.md, "Minimum search"): where an uncertified
    /// interval's lower bound (`search.floor`) lies more than the tolerance below the value, V is
    /// that bound ([`MinimiserKind::Bound`]), so an unresolved search errs on the unsafe side.
    /// With it, the gradient of h used at the minimiser (grad h there, or its part across the
    /// path at a kink; zero where V is capped), from which a moving obstacle's dV/dt = -g . v
    /// follows (docs/math.md, "Moving obstacles").
    pub fn finish(
        self,
        horizon: &HorizonTime<N>,
        cap: f64,
        search: &Search,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error> {
        if self.best.is_none() && search.floor < cap {
            // No minimiser was located (a bracket left at the depth limit), but an interval was
            // left uncertified: its lower bound is the value, with no gradient to give (errs on
            // the unsafe side; before, this read as an internal error).
            if !search.floor.is_finite() {
                return Err(Error::NotFinite {
                    what: "lower bound of h over an interval the search could not certify",
                });
            }
            let sample = ValueSample {
                value: search.floor,
                gradient: SVector::zeros(),
                minimiser: Minimiser {
                    time: 0.0,
                    kind: MinimiserKind::Bound,
                    tie: false,
                    head_on: false,
                },
                horizon: horizon.time,
            };
            return Ok((sample, SVector::zeros()));
        }
        let (mut sample, slope) = self.attained(horizon, cap)?;
        if search.floor < sample.value - search.tolerance {
            if !search.floor.is_finite() {
                // An interval left uncertified whose ball bound is not finite either (a safety
                // function answering NaN there): no lower bound is known, so no value.
                return Err(Error::NotFinite {
                    what: "lower bound of h over an interval the search could not certify",
                });
            }
            sample.value = search.floor;
            sample.minimiser.kind = MinimiserKind::Bound;
        }
        Ok((sample, slope))
    }

    fn attained(
        self,
        horizon: &HorizonTime<N>,
        cap: f64,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error> {
        let capped = |time| {
            (
                ValueSample {
                    value: cap,
                    gradient: SVector::zeros(),
                    minimiser: Minimiser {
                        time,
                        kind: MinimiserKind::Capped,
                        tie: false,
                        head_on: false,
                    },
                    horizon: horizon.time,
                },
                SVector::zeros(),
            )
        };
        let Some(c) = self.best else {
            // tau = 0 is offered when g' >= 0 there, tau = T when g' < 0 there, and otherwise a
            // bracket holds the minimum; the search skips only brackets that lie above the cap
            // or above an attained value (docs/math.md, "Minimum search"). So no candidate
            // means every bracket lay above the cap: V = h_eta. Without a cap this cannot
            // happen, and no value is reported without a minimiser.
            return if cap.is_finite() {
                Ok(capped(horizon.time))
            } else {
                Err(Error::NoMinimiser)
            };
        };
        if c.value >= cap {
            return Ok(capped(c.time));
        }
        let mut head_on = false;
        let (gradient, slope) = match c.kind {
            MinimiserKind::Start => (c.grad_h, c.grad_h),
            MinimiserKind::Interior => {
                let (g, kink) = across_path(&c.grad_h, &c.velocity);
                head_on = kink;
                (c.sensitivity.transpose() * g, g)
            }
            // The paper's formula misses the second term (docs/math.md, "Gradient of V").
            MinimiserKind::HorizonEnd => (
                c.sensitivity.transpose() * c.grad_h + c.grad_h.dot(&c.velocity) * horizon.gradient,
                c.grad_h,
            ),
            MinimiserKind::Capped | MinimiserKind::Learned | MinimiserKind::Bound => {
                (SVector::zeros(), SVector::zeros())
            }
        };
        Ok((
            ValueSample {
                value: c.value,
                gradient,
                minimiser: Minimiser {
                    time: c.time,
                    kind: c.kind,
                    tie: self.tie,
                    head_on,
                },
                horizon: horizon.time,
            },
            slope,
        ))
    }
}

/// The gradient of h to use at an interior minimiser y with f = f(y), and whether the minimum is a
/// kink.
///
/// At an interior minimiser grad V . f(x) = 0 (V does not change along the flow), i.e. the
/// gradient used must be orthogonal to f(y). At a smooth minimum grad h is already orthogonal up to
/// the refinement error, which this removes. At a kink (a V-shaped minimum) the one-sided limit
/// is taken: the component across the path, rescaled to ||grad h|| (exact for a signed distance,
/// whose gradient has unit length). Exactly head-on (no component across the path, or grad h = 0
/// at a ball's centre), the side is fixed: f rotated by +90 degrees in 2-D, in more dimensions the
/// unit vector across f closest to the coordinate axis least aligned with f (docs/math.md,
/// "Ties and head-on").
pub(crate) fn across_path<const N: usize>(
    g: &SVector<f64, N>,
    f: &SVector<f64, N>,
) -> (SVector<f64, N>, bool) {
    let f_norm = f.norm();
    if f_norm == 0.0 || N < 2 {
        return (*g, false);
    }
    let f_hat = f / f_norm;
    let g_norm = g.norm();
    let along = g.dot(&f_hat);
    let kink = along.abs() > KINK_THRESHOLD * g_norm || g_norm == 0.0;
    let across = g - along * f_hat;
    let across_norm = across.norm();
    if across_norm > HEAD_ON_THRESHOLD * g_norm && g_norm > 0.0 {
        if kink {
            (across * (g_norm / across_norm), true)
        } else {
            (across, false)
        }
    } else {
        let magnitude = if g_norm > 0.0 { g_norm } else { 1.0 };
        (perpendicular(&f_hat) * magnitude, true)
    }
}

/// A fixed unit vector orthogonal to the unit vector `u` (N >= 2): u rotated by +90 degrees in 2-D.
pub(crate) fn perpendicular<const N: usize>(u: &SVector<f64, N>) -> SVector<f64, N> {
    let mut p = SVector::<f64, N>::zeros();
    if N == 2 {
        p[0] = -u[1];
        p[1] = u[0];
        return p;
    }
    let mut k = 0;
    for i in 1..N {
        if u[i].abs() < u[k].abs() {
            k = i;
        }
    }
    p[k] = 1.0;
    let p = p - p.dot(u) * u;
    p / p.norm()
}

/// Brent's root finder on [a, b] with d(a) < 0 <= d(b): returns t with |t - t*| <= tolerance
/// (t* a sign change of d). Superlinear where d is smooth, bisection-safe where it jumps (kinks).
pub(crate) fn bracketed_root(
    mut d: impl FnMut(f64) -> f64,
    a: f64,
    b: f64,
    da: f64,
    db: f64,
    tolerance: f64,
) -> f64 {
    let (mut a, mut b, mut fa, mut fb) = (a, b, da, db);
    if fb == 0.0 {
        return b;
    }
    let (mut c, mut fc) = (a, fa);
    let mut e = b - a;
    let mut step = e;
    for _ in 0..200 {
        if (fb > 0.0) == (fc > 0.0) {
            c = a;
            fc = fa;
            e = b - a;
            step = e;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol = 2.0 * f64::EPSILON * b.abs() + 0.5 * tolerance;
        let half = 0.5 * (c - b);
        if half.abs() <= tol || fb == 0.0 {
            return b;
        }
        if e.abs() >= tol && fa.abs() > fb.abs() {
            // Secant or inverse quadratic interpolation.
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * half * s;
                q = 1.0 - s;
            } else {
                let qa = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * half * qa * (qa - r) - (b - a) * (r - 1.0));
                q = (qa - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * half * q - (tol * q).abs()).min((e * q).abs()) {
                e = step;
                step = p / q;
            } else {
                step = half;
                e = step;
            }
        } else {
            step = half;
            e = step;
        }
        a = b;
        fa = fb;
        b += if step.abs() > tol {
            step
        } else {
            tol.copysign(half)
        };
        fb = d(b);
    }
    b
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn root_finder_converges_on_smooth_and_jumping_functions() {
        let t = bracketed_root(|t| t * t * t - 2.0, 0.0, 2.0, -2.0, 6.0, 1e-14);
        assert!((t - 2f64.cbrt()).abs() < 1e-13);
        let mut calls = 0;
        let t = bracketed_root(
            |t| {
                calls += 1;
                if t < 0.3 {
                    -1.0
                } else {
                    1.0
                }
            },
            0.0,
            1.0,
            -1.0,
            1.0,
            1e-12,
        );
        assert!((t - 0.3).abs() < 1e-12);
        assert!(calls < 100);
    }

    #[test]
    fn perpendicular_is_unit_and_orthogonal() {
        let u = Vector2::new(0.6, 0.8);
        assert_eq!(perpendicular(&u), Vector2::new(-0.8, 0.6));
        let u = Vector3::new(1.0, 2.0, -0.5).normalize();
        let p = perpendicular(&u);
        assert!(p.dot(&u).abs() < 1e-15 && (p.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn head_on_rule_picks_the_left_side_in_2d() {
        let f = Vector2::new(-2.0, 0.0);
        // grad h parallel to f (a rollout through the centre): the rule picks f rotated +90 deg.
        let (g, kink) = across_path(&Vector2::new(1.0, 0.0), &f);
        assert!(kink);
        assert_eq!(g, Vector2::new(0.0, -1.0));
        // grad h = 0 at the exact centre: same side, unit length.
        let (g, _) = across_path(&Vector2::zeros(), &f);
        assert_eq!(g, Vector2::new(0.0, -1.0));
        // A smooth minimum keeps its (orthogonal) gradient.
        let (g, kink) = across_path(&Vector2::new(1e-12, 1.0), &f);
        assert!(!kink && (g - Vector2::new(0.0, 1.0)).norm() < 1e-15);
    }
}
