//! The certified minimum search over the rollout window (docs/math.md, "Minimum search").
//!
//! g(tau) = h(phi_tau(x)) is sampled ("probed") at the ends of intervals covering [0, T(x)]. Each
//! interval is either
//! - a *bracket* (g' < 0 at its start, >= 0 at its end): its local minimiser is located by
//!   Brent's root finder on g' and offered as a candidate, and the interval is split there; or
//! - *certified*: a lower bound of g over it is at least the threshold below the best value
//!   attained so far (so no minimum deeper than the value tolerance can hide in it); or
//! - split (see [`split`]), and both parts examined in turn.
//!
//! The lower bound of an interval [a, b] is the larger of
//! - the Taylor bound: where g(t) >= g(s) + g'(s) (t - s) - m (t - s)^2 / 2 for s, t in [a, b],
//!   the minimum over t of the larger of the two concave envelopes from s = a and s = b
//!   ([`taylor_lower_bound`]);
//! - the safety function's own bound over a ball that contains the path on [a, b].
//!
//! m = G A + c F^2 comes from the path (its speed F and acceleration A bounds: the flow's window
//! bounds, or the dense output's polynomial) and the safety function's curvature bounds over the
//! same ball (gradient G, concavity c; c = 0 for a convex h). Where neither
//! bound can certify an interval within the depth or probe limits, its lower bound enters the
//! value instead (V errs on the unsafe side) and the sample says so ([`crate::MinimiserKind::Bound`]).
//!
//! Nothing is allocated: intervals are refined recursively, depth first, to a bounded depth.

use crate::Error;
use nalgebra::SVector;

/// Depth limit of the bisection (an interval is split at most this many times).
pub(crate) const MAX_DEPTH: usize = 60;

/// g and g' at one time, with the state there (and whatever else the path keeps of that point,
/// `extra`: a closed-form flow's velocity and window data).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Probe<const N: usize, X = ()> {
    /// tau (s).
    pub t: f64,
    /// g(tau) = h(phi_tau(x)).
    pub g: f64,
    /// g'(tau) = grad h . d phi_tau / d tau.
    pub d: f64,
    /// phi_tau(x).
    pub y: SVector<f64, N>,
    /// The probe is a located local minimiser (the end of the split of a bracket).
    pub minimiser: bool,
    /// What the path keeps of the point besides the state.
    pub extra: X,
}

/// What the search needs of a path: probes, bounds over an interval, and the location of a
/// bracketed minimiser (which the path offers to its candidate tracker).
pub(crate) trait Path<const N: usize> {
    /// What a probe keeps besides the state ([`Probe::extra`]).
    type Extra: Copy;
    /// g, g' and the state at time t; an error for a non-finite h, grad h or velocity.
    fn probe(&mut self, t: f64) -> Result<Probe<N, Self::Extra>, Error>;
    /// m such that g(t) >= g(s) + g'(s) (t - s) - m (t - s)^2 / 2 for s, t in [a, b]
    /// (+infinity when unknown), and the radius of a ball around a's state that contains the
    /// path on [a, b].
    fn bend(&self, a: &Probe<N, Self::Extra>, b: &Probe<N, Self::Extra>) -> (f64, f64);
    /// A lower bound of h over the ball of `radius` around a's state.
    fn ball_bound(&self, a: &Probe<N, Self::Extra>, radius: f64) -> f64;
    /// Locates the minimiser in the bracket [a, b] (g'(a) < 0 <= g'(b)), offers it as a candidate
    /// and returns its probe.
    fn locate(
        &mut self,
        a: &Probe<N, Self::Extra>,
        b: &Probe<N, Self::Extra>,
    ) -> Result<Probe<N, Self::Extra>, Error>;
}

/// The running state of one search.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Search {
    /// The smallest g attained at a probe or candidate so far (an upper bound of the minimum).
    pub best: f64,
    /// The cap h_eta (+infinity without): V is the minimum of the window and the cap, so nothing
    /// above the cap needs resolving.
    pub cap: f64,
    /// No interval may hide a value below the threshold of `best` by more than this.
    pub tolerance: f64,
    /// The lowest lower bound of an interval that could not be certified (+infinity if none).
    pub floor: f64,
    /// Probes left for refinement.
    pub budget: usize,
    /// Local minima within this of the best are ties (they must be located, never skipped).
    pub tie: f64,
}

impl Search {
    pub fn new(cap: f64, tolerance: f64, tie: f64, budget: usize) -> Self {
        Self {
            best: f64::INFINITY,
            cap,
            tolerance,
            floor: f64::INFINITY,
            budget,
            tie,
        }
    }

    /// Records an attained value.
    #[inline]
    pub fn attained(&mut self, g: f64) {
        self.best = self.best.min(g);
    }

    /// The level an interval's lower bound must reach to be certified: `tolerance` below the best
    /// value (or the cap, if lower), but never below zero while that value is non-negative, so a
    /// safe verdict is never given on an uncertified interval.
    #[inline]
    pub fn threshold(&self) -> f64 {
        let level = self.best.min(self.cap);
        if level >= 0.0 {
            (level - self.tolerance).max(0.0)
        } else {
            level - self.tolerance
        }
    }
}

/// The minimum over [a, b] of max(L_a, L_b), L_a(t) = g(a) + g'(a)(t - a) - m (t - a)^2 / 2 and
/// L_b(t) = g(b) + g'(b)(t - b) - m (t - b)^2 / 2: a lower bound of g on [a, b] when g bends down
/// by at most m (in particular when g'' >= -m).
/// Both envelopes are concave and their difference is affine, so the minimum of the larger is at
/// an end or where they cross.
#[inline]
pub(crate) fn taylor_lower_bound(
    t_a: f64,
    g_a: f64,
    d_a: f64,
    t_b: f64,
    g_b: f64,
    d_b: f64,
    m: f64,
) -> f64 {
    if !m.is_finite() {
        return f64::NEG_INFINITY;
    }
    let w = t_b - t_a;
    let half_mw2 = 0.5 * m * w * w;
    let at_a = g_a.max(g_b - d_b * w - half_mw2);
    let at_b = g_b.max(g_a + d_a * w - half_mw2);
    let mut bound = at_a.min(at_b);
    // L_a - L_b = c0 + c1 s, s = t - t_a.
    let c0 = g_a - g_b + d_b * w + half_mw2;
    let c1 = d_a - d_b - m * w;
    if c1 != 0.0 {
        let s = -c0 / c1;
        if s > 0.0 && s < w {
            bound = bound.min(g_a + d_a * s - 0.5 * m * s * s);
        }
    }
    bound
}

/// Certifies [a, b] (see the module docs): locates every bracketed minimiser the probes reveal,
/// bisects where the bounds are too weak, and records what cannot be resolved in `search.floor`.
/// Recursive, depth first and left first, at most [`MAX_DEPTH`] deep (nothing is allocated, and
/// only the frames in use are on the stack).
#[inline]
pub(crate) fn certify<const N: usize, P: Path<N>>(
    path: &mut P,
    search: &mut Search,
    a: Probe<N, P::Extra>,
    b: Probe<N, P::Extra>,
) -> Result<(), Error> {
    // The common case, inline: an interval that is no bracket and whose Taylor envelopes stay
    // above the threshold.
    let mut known = None;
    if !(a.d < 0.0 && b.d >= 0.0) {
        let bend = path.bend(&a, &b);
        if taylor_certifies(a.t, a.g, a.d, b.t, b.g, b.d, bend.0, search.threshold()) {
            return Ok(());
        }
        known = Some(bend);
    }
    refine(path, search, &a, &b, 0, known)
}

/// Whether [`taylor_lower_bound`] >= `threshold`, without its division where an end already
/// decides.
#[inline]
fn taylor_certifies(
    t_a: f64,
    g_a: f64,
    d_a: f64,
    t_b: f64,
    g_b: f64,
    d_b: f64,
    m: f64,
    threshold: f64,
) -> bool {
    if !(m.is_finite() && g_a >= threshold && g_b >= threshold) {
        return false;
    }
    let w = t_b - t_a;
    let half_mw2 = 0.5 * m * w * w;
    // Each envelope is concave, so its minimum over [a, b] is at an end: if either stays above
    // the threshold at the far end, it does throughout.
    if g_a + d_a * w - half_mw2 >= threshold || g_b - d_b * w - half_mw2 >= threshold {
        return true;
    }
    taylor_lower_bound(t_a, g_a, d_a, t_b, g_b, d_b, m) >= threshold
}

/// `known`: the interval's [`Path::bend`], where the caller has it already.
fn refine<const N: usize, P: Path<N>>(
    path: &mut P,
    search: &mut Search,
    a: &Probe<N, P::Extra>,
    b: &Probe<N, P::Extra>,
    depth: usize,
    known: Option<(f64, f64)>,
) -> Result<(), Error> {
    let (mut a, mut b) = (*a, *b);
    let mut known = known;
    // Each pass handles [a, b]; a march (a split at the reach of one end's envelope) refines the
    // piece at that end one level deeper and goes on with the rest in the next pass at the same
    // depth: a march is a loop, bounded by the probe budget, not a descent bounded by the depth
    // limit, which long horizons with small certified pieces used to exhaust, leaving a `Bound`
    // far below the minimum (docs/math.md, "Minimum search"). The stack still grows only with
    // bisections and brackets.
    loop {
        let (bend, radius) = match known.take() {
            Some(bend) => bend,
            None => path.bend(&a, &b),
        };
        let taylor = taylor_lower_bound(a.t, a.g, a.d, b.t, b.g, b.d, bend);
        if a.d < 0.0 && b.d >= 0.0 && !a.minimiser && !b.minimiser && depth < MAX_DEPTH {
            // A bracket whose whole interval lies above the best value by more than the tie
            // tolerance holds neither the minimiser nor a tie with it: not worth locating.
            if taylor > search.best.min(search.cap) + search.tie {
                return Ok(());
            }
            let m = path.locate(&a, &b)?;
            search.attained(m.g);
            if m.t > a.t && m.t < b.t {
                refine(path, search, &a, &m, depth + 1, None)?;
                return refine(path, search, &m, &b, depth + 1, None);
            }
        }
        let threshold = search.threshold();
        if taylor >= threshold {
            return Ok(());
        }
        // NaN bounds compare false and are never certified.
        let ball = path.ball_bound(&a, radius);
        let lower = if ball.is_nan() || taylor.is_nan() {
            f64::NAN
        } else {
            ball.max(taylor)
        };
        if lower >= threshold {
            return Ok(());
        }
        let (mut mid, mut side) = split(&a, &b, bend, threshold);
        if side != Side::Middle {
            // Where the bend bound comes from the size of the interval's ball (a concavity that
            // grows as the ball nears a star's centre), halving the interval tightens it far more
            // than marching with it: bisect.
            let half = Probe {
                t: 0.5 * (a.t + b.t),
                ..a
            };
            if path.bend(&a, &half).0 < 0.25 * bend {
                mid = half.t;
                side = Side::Middle;
            }
        }
        if depth >= MAX_DEPTH || search.budget == 0 || !(mid > a.t && mid < b.t) {
            search.floor = search.floor.min(if lower.is_nan() {
                f64::NEG_INFINITY
            } else {
                lower
            });
            return Ok(());
        }
        search.budget -= 1;
        let m = path.probe(mid)?;
        search.attained(m.g);
        match side {
            Side::Low => {
                refine(path, search, &a, &m, depth + 1, None)?;
                a = m;
            }
            Side::High => {
                refine(path, search, &m, &b, depth + 1, None)?;
                b = m;
            }
            Side::Middle => {
                refine(path, search, &a, &m, depth + 1, None)?;
                return refine(path, search, &m, &b, depth + 1, None);
            }
        }
    }
}

/// Which piece of a split is the one its envelope certifies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    /// [a, split]: marched from a.
    Low,
    /// [split, b]: marched from b.
    High,
    /// A bisection.
    Middle,
}

/// How far past the one-sided reach [`split`] places its probe.
const OVERSHOOT: f64 = 1.9;

/// Where to split an interval that could not be certified: past the piece next to its lower end
/// that the Taylor envelope from that end alone certifies, so that the piece needs no further work.
/// Marching away from a low point (a located minimum) the pieces grow geometrically, where halving
/// would need as many probes as the bit depth of the tolerance. Where that piece is negligible (a
/// flat stretch at the threshold), at the midpoint.
#[inline]
fn split<const N: usize, X>(
    a: &Probe<N, X>,
    b: &Probe<N, X>,
    bend: f64,
    threshold: f64,
) -> (f64, Side) {
    let w = b.t - a.t;
    let mid = 0.5 * (a.t + b.t);
    if !(bend > 0.0 && bend.is_finite()) {
        return (mid, Side::Middle);
    }
    // The largest s with g + d s - m s^2 / 2 >= threshold.
    let reach = |g: f64, d: f64| {
        let slack = g - threshold;
        (d + (d * d + 2.0 * bend * slack).sqrt()) / bend
    };
    // Past the one-sided reach by OVERSHOOT: the Taylor bound from both ends then still
    // certifies the piece near a quadratic minimum (pieces grow by about 5 instead of 3).
    // Marching only pays from an end that g rises away from (a located minimiser, or a slope
    // out of the interval). Where g still falls from the low end into the interval, a minimum
    // lies inside: the reach there is about slack / |g'|, tiny, and the march crept towards
    // that minimum until the depth limit left the interval uncertified (a `Bound`, false
    // unsafe). Bisecting finds the sign change of g', which is then located.
    let (t, s, side) = if a.g <= b.g {
        if a.d < 0.0 && !a.minimiser {
            return (mid, Side::Middle);
        }
        (a.t, OVERSHOOT * reach(a.g, a.d), Side::Low)
    } else {
        if b.d > 0.0 && !b.minimiser {
            return (mid, Side::Middle);
        }
        (b.t, -OVERSHOOT * reach(b.g, -b.d), Side::High)
    };
    // t + s can round onto an end when s is within an ulp of w: the split must be strictly
    // inside, or the interval would be given up uncertified.
    let at = t + s;
    if s.abs() > 1e-6 * w && at > a.t && at < b.t {
        (at, side)
    } else {
        (mid, Side::Middle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Taylor bound is below g for random quadratics and cubics whose |g''| <= m.
    #[test]
    fn taylor_bound_is_a_lower_bound() {
        let mut seed = 12345u64;
        let mut uniform = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            // g(t) = c0 + c1 t + c2 t^2 + c3 t^3 on [0, 1]: |g''| <= 2 |c2| + 6 |c3|.
            let c = [uniform(), uniform(), uniform(), uniform()];
            let g = |t: f64| c[0] + c[1] * t + c[2] * t * t + c[3] * t * t * t;
            let d = |t: f64| c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t;
            let m = 2.0 * c[2].abs() + 6.0 * c[3].abs();
            let bound = taylor_lower_bound(0.0, g(0.0), d(0.0), 1.0, g(1.0), d(1.0), m);
            let true_min = (0..=10_000)
                .map(|k| g(k as f64 / 10_000.0))
                .fold(f64::INFINITY, f64::min);
            assert!(bound <= true_min + 1e-12, "{c:?}: {bound} > {true_min}");
        }
        // Exact where g'' = -m: g = -(t - 1/2)^2 on [0, 1], minimum -1/4 at both ends.
        let bound = taylor_lower_bound(0.0, -0.25, 1.0, 1.0, -0.25, -1.0, 2.0);
        assert!((bound + 0.25).abs() < 1e-15);
        // For g = t^2 - t (g'' = +2, minimum -1/4) the envelopes cross at t = 1/2 at -3/4.
        let bound = taylor_lower_bound(0.0, 0.0, -1.0, 1.0, 0.0, 1.0, 2.0);
        assert!((bound + 0.75).abs() < 1e-15);
    }

    /// A split whose one-sided reach lands within an ulp of the far end must still fall strictly
    /// inside (found on a moving obstacle's relative path: the split point rounded onto b and
    /// the interval was given up, V reported as a lower bound 1.5e-4 below the attained value).
    #[test]
    fn a_split_falls_strictly_inside_the_interval() {
        let probe = |t: f64, g: f64, d: f64| Probe {
            t,
            g,
            d,
            y: nalgebra::Vector2::zeros(),
            minimiser: false,
            extra: (),
        };
        let a = probe(3.8001858727481657, -0.1668735666187897, 0.148390875611207);
        let b = probe(3.9885604115374718, -0.10801578151505897, 0.6067848634527417);
        let (at, _) = split(&a, &b, 10.27763640352744, -0.20267411353787876);
        assert!(at > a.t && at < b.t, "{at}");
        // Random intervals: always strictly inside.
        let mut seed = 99u64;
        let mut uniform = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..10_000 {
            let t = 100.0 * uniform();
            let a = probe(t, uniform() - 0.5, 2.0 * uniform() - 1.0);
            let b = probe(t + uniform() + 1e-9, uniform() - 0.5, 2.0 * uniform() - 1.0);
            let threshold = a.g.min(b.g) - uniform();
            let (at, _) = split(&a, &b, 10.0 * uniform(), threshold);
            assert!(at > a.t && at < b.t, "{a:?} {b:?}: {at}");
        }
    }

    #[test]
    fn threshold_never_certifies_a_safe_verdict_below_zero() {
        let mut s = Search::new(f64::INFINITY, 1e-6, 1e-9, 10);
        s.attained(5e-7);
        assert_eq!(s.threshold(), 0.0);
        s.attained(-1.0);
        assert!((s.threshold() + 1.0 + 1e-6).abs() < 1e-15);
        let capped = Search::new(0.2, 1e-6, 1e-9, 10);
        assert!((capped.threshold() - (0.2 - 1e-6)).abs() < 1e-15);
    }
}
