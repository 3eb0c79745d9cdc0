//! Thinning plotted polylines to what the figure's resolution shows (the numbers stay whole in
//! the JSON files): Douglas-Peucker in pixel units, with the ends and the extreme points (lowest
//! and highest x and y) always kept, so every dropped point lies within the tolerance of the
//! thinned polyline and the drawn extent does not change. Contour segments are chained into
//! polylines first ([`chain`]).

use std::collections::HashMap;

/// The tolerance of the figures: half a pixel.
pub const TOLERANCE_PX: f64 = 0.5;

/// Distance from `p` to the segment `a`-`b` (pixel units).
pub fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
    ((p.0 - qx).powi(2) + (p.1 - qy).powi(2)).sqrt()
}

/// The indices of `points` kept by Douglas-Peucker on `first..=last` (both kept): a span is
/// replaced by its chord when every point of it is within `tolerance` of the chord, otherwise
/// split at its farthest point. Iterative, so long runs cannot overflow the stack.
fn douglas_peucker(
    points: &[(f64, f64)],
    first: usize,
    last: usize,
    tolerance: f64,
    keep: &mut [bool],
) {
    let mut spans = vec![(first, last)];
    while let Some((a, b)) = spans.pop() {
        keep[a] = true;
        keep[b] = true;
        if b <= a + 1 {
            continue;
        }
        let (mut farthest, mut distance) = (a, 0.0);
        for (k, p) in points.iter().enumerate().take(b).skip(a + 1) {
            let d = segment_distance(*p, points[a], points[b]);
            if d > distance {
                (farthest, distance) = (k, d);
            }
        }
        // A NaN distance (non-finite point) also splits, so no such point is ever dropped.
        if distance > tolerance || distance.is_nan() {
            spans.push((a, farthest));
            spans.push((farthest, b));
        }
    }
}

/// `points` (data units) thinned so that every point is within `tolerance` pixels of the thinned
/// polyline, where a data unit is `scale.0` pixels along x and `scale.1` along y. The first and
/// last points and the first point of lowest and of highest x and y are kept; the result is a
/// subsequence of `points` in order.
pub fn thin(points: &[(f64, f64)], scale: (f64, f64), tolerance: f64) -> Vec<(f64, f64)> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let pixels: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.0 * scale.0, p.1 * scale.1))
        .collect();
    let mut anchors = vec![0, points.len() - 1];
    let extreme = |better: &dyn Fn(f64, f64) -> bool, axis: usize| {
        let coordinate = |p: &(f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let mut best = 0;
        for (k, p) in points.iter().enumerate() {
            if better(coordinate(p), coordinate(&points[best])) {
                best = k;
            }
        }
        best
    };
    for axis in 0..2 {
        anchors.push(extreme(&|a, b| a < b, axis));
        anchors.push(extreme(&|a, b| a > b, axis));
    }
    anchors.sort_unstable();
    anchors.dedup();
    let mut keep = vec![false; points.len()];
    for pair in anchors.windows(2) {
        douglas_peucker(&pixels, pair[0], pair[1], tolerance, &mut keep);
    }
    points
        .iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(p, _)| *p)
        .collect()
}

/// Segments [x1, y1, x2, y2] (as marching squares gives them, unordered) joined into polylines
/// where an end of one meets an end of another, ends compared after rounding to `resolution`
/// (data units; a shared crossing point is computed from either cell, so the two copies may
/// differ in the last bits). Every segment appears in exactly one polyline, in one direction.
pub fn chain(segments: &[[f64; 4]], resolution: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let key = |x: f64, y: f64| {
        (
            (x / resolution.0).round() as i64,
            (y / resolution.1).round() as i64,
        )
    };
    // Segment ends by key: (segment, which end).
    let mut ends: HashMap<(i64, i64), Vec<(usize, usize)>> = HashMap::new();
    for (k, s) in segments.iter().enumerate() {
        ends.entry(key(s[0], s[1])).or_default().push((k, 0));
        ends.entry(key(s[2], s[3])).or_default().push((k, 1));
    }
    let end = |s: &[f64; 4], e: usize| if e == 0 { (s[0], s[1]) } else { (s[2], s[3]) };
    let mut used = vec![false; segments.len()];
    // The next unused segment touching `at`, and its end there.
    let next = |at: (f64, f64), used: &[bool]| -> Option<(usize, usize)> {
        ends.get(&key(at.0, at.1))?
            .iter()
            .copied()
            .find(|(k, _)| !used[*k])
    };
    let mut out = Vec::new();
    for start in 0..segments.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let s = &segments[start];
        let mut line = vec![end(s, 0), end(s, 1)];
        // Forward from the last point, then backward from the first.
        for forward in [true, false] {
            loop {
                let at = if forward {
                    line[line.len() - 1]
                } else {
                    line[0]
                };
                let Some((k, e)) = next(at, &used) else { break };
                used[k] = true;
                let far = end(&segments[k], 1 - e);
                if forward {
                    line.push(far);
                } else {
                    line.insert(0, far);
                }
            }
        }
        out.push(line);
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// Distance from `p` to the polyline `line` (pixel units).
    fn polyline_distance(p: (f64, f64), line: &[(f64, f64)]) -> f64 {
        if line.len() == 1 {
            return segment_distance(p, line[0], line[0]);
        }
        line.windows(2)
            .map(|w| segment_distance(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }

    /// A seeded wiggly path: a slow spiral with noise and repeated points, as closed-loop traces
    /// near a goal.
    fn path(n: usize, seed: u64) -> Vec<(f64, f64)> {
        let mut state = seed;
        let mut noise = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        (0..n)
            .map(|k| {
                let t = k as f64 / n as f64;
                let r = 3.0 * (-3.0 * t).exp();
                let a = 12.0 * t;
                (
                    r * a.cos() + 0.002 * noise(),
                    0.5 * r * a.sin() + 0.002 * noise(),
                )
            })
            .collect()
    }

    /// Every point of the original lies within the tolerance of the thinned polyline (measured in
    /// pixels), the thinned polyline is a subsequence with the same ends and extreme points, and
    /// it is much shorter.
    #[test]
    fn every_point_is_within_the_tolerance_of_the_thinned_polyline() {
        for (seed, scale) in [(1, (100.0, 100.0)), (2, (250.0, 40.0)), (3, (7.0, 900.0))] {
            let points = path(5000, seed);
            let kept = thin(&points, scale, TOLERANCE_PX);
            let px = |p: &(f64, f64)| (p.0 * scale.0, p.1 * scale.1);
            let kept_px: Vec<_> = kept.iter().map(px).collect();
            for p in &points {
                let d = polyline_distance(px(p), &kept_px);
                assert!(d <= TOLERANCE_PX, "seed {seed}: {p:?} is {d} px away");
            }
            assert_eq!(kept.first(), points.first());
            assert_eq!(kept.last(), points.last());
            let mut at = 0;
            for k in &kept {
                at += points[at..].iter().position(|p| p == k).unwrap() + 1;
            }
            for axis in 0..2 {
                let c = |p: &(f64, f64)| if axis == 0 { p.0 } else { p.1 };
                let lo = points.iter().map(c).fold(f64::INFINITY, f64::min);
                let hi = points.iter().map(c).fold(f64::NEG_INFINITY, f64::max);
                assert!(kept.iter().any(|p| c(p) == lo) && kept.iter().any(|p| c(p) == hi));
            }
            assert!(
                kept.len() < points.len() / 5,
                "{} of {}",
                kept.len(),
                points.len()
            );
        }
    }

    /// A straight run reduces to its ends, and short lines are untouched.
    #[test]
    fn a_straight_run_keeps_its_ends_only() {
        let line: Vec<(f64, f64)> = (0..100).map(|k| (k as f64, 2.0 * k as f64)).collect();
        assert_eq!(
            thin(&line, (1.0, 1.0), TOLERANCE_PX),
            vec![line[0], line[99]]
        );
        let two = vec![(0.0, 0.0), (1.0, 1.0)];
        assert_eq!(thin(&two, (1.0, 1.0), TOLERANCE_PX), two);
    }

    /// Chained segments of a circle's level set form one closed polyline through every segment.
    /// The radius 1.03 puts no grid node (multiples of 0.1) on the circle: a node exactly on the
    /// level set is a degenerate marching-squares case, not what this test is about.
    #[test]
    fn chain_joins_the_segments_of_a_closed_contour() {
        let n = 41;
        let g = reach_value::Grid {
            x_min: -2.0,
            x_max: 2.0,
            y_min: -2.0,
            y_max: 2.0,
            nx: n,
            ny: n,
        };
        let values: Vec<f64> = (0..n * n)
            .map(|k| g.node(k % n, k / n).norm() - 1.03)
            .collect();
        let segments = crate::contour::level_set(&g, &values, 0.0);
        let lines = chain(&segments, (1e-9, 1e-9));
        assert_eq!(lines.len(), 1);
        let line = &lines[0];
        assert_eq!(line.len(), segments.len() + 1);
        let (a, b) = (line[0], line[line.len() - 1]);
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
    }
}
