//! Marching squares: the segments of a level set of values on a uniform grid.

use reach_value::Grid;

/// The segments [x1, y1, x2, y2] of {value = level} of `values` on `g` (row-major, index
/// j * nx + i, as `reach_value::Landscape`), by linear interpolation along cell edges. Cells with
/// a NaN corner are skipped; saddle cells are split by the sign of the cell mean.
pub fn level_set(g: &Grid, values: &[f64], level: f64) -> Vec<[f64; 4]> {
    let dx = (g.x_max - g.x_min) / (g.nx - 1) as f64;
    let dy = (g.y_max - g.y_min) / (g.ny - 1) as f64;
    let mut segments = Vec::new();
    let at = |i: usize, j: usize| values[j * g.nx + i] - level;
    for j in 0..g.ny.saturating_sub(1) {
        for i in 0..g.nx.saturating_sub(1) {
            // Corners counter-clockwise from the lower left.
            let c = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
            if c.iter().any(|v| v.is_nan()) {
                continue;
            }
            let p = [
                (i as f64, j as f64),
                (i as f64 + 1.0, j as f64),
                (i as f64 + 1.0, j as f64 + 1.0),
                (i as f64, j as f64 + 1.0),
            ];
            // Crossing points on the four edges (edge e joins corner e and e + 1).
            let mut crossings: Vec<(usize, (f64, f64))> = Vec::with_capacity(4);
            for e in 0..4 {
                let (a, b) = (c[e], c[(e + 1) % 4]);
                if (a < 0.0) != (b < 0.0) {
                    let t = a / (a - b);
                    let (pa, pb) = (p[e], p[(e + 1) % 4]);
                    crossings.push((e, (pa.0 + t * (pb.0 - pa.0), pa.1 + t * (pb.1 - pa.1))));
                }
            }
            let world = |q: (f64, f64)| (g.x_min + q.0 * dx, g.y_min + q.1 * dy);
            let mut push = |a: (f64, f64), b: (f64, f64)| {
                let (a, b) = (world(a), world(b));
                segments.push([a.0, a.1, b.0, b.1]);
            };
            match crossings.len() {
                2 => push(crossings[0].1, crossings[1].1),
                4 => {
                    // Saddle: join edges so that the cell centre's side stays connected.
                    let centre_negative = c.iter().sum::<f64>() < 0.0;
                    let corner0_negative = c[0] < 0.0;
                    if centre_negative == corner0_negative {
                        push(crossings[0].1, crossings[1].1);
                        push(crossings[2].1, crossings[3].1);
                    } else {
                        push(crossings[3].1, crossings[0].1);
                        push(crossings[1].1, crossings[2].1);
                    }
                }
                _ => {}
            }
        }
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_level_set_lies_on_the_circle() {
        let n = 41;
        let (x0, dx) = (-2.0, 4.0 / (n - 1) as f64);
        let values: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k % n, k / n);
                let (x, y) = (x0 + i as f64 * dx, x0 + j as f64 * dx);
                (x * x + y * y).sqrt() - 1.0
            })
            .collect();
        let g = Grid {
            x_min: x0,
            x_max: 2.0,
            y_min: x0,
            y_max: 2.0,
            nx: n,
            ny: n,
        };
        let segments = level_set(&g, &values, 0.0);
        assert!(segments.len() > 40);
        let mut length = 0.0;
        for s in &segments {
            for (x, y) in [(s[0], s[1]), (s[2], s[3])] {
                assert!(((x * x + y * y).sqrt() - 1.0).abs() < 0.01);
            }
            length += ((s[2] - s[0]).powi(2) + (s[3] - s[1]).powi(2)).sqrt();
        }
        assert!((length - std::f64::consts::TAU).abs() < 0.01, "{length}");
    }
}
