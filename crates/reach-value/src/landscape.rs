//! Value landscapes over a 2-D grid, evaluated in parallel with rayon (for figures).

use crate::ValueFunction;
use nalgebra::Vector2;
use rayon::prelude::*;

/// A uniform grid over [x_min, x_max] x [y_min, y_max] with `nx` by `ny` nodes (nx, ny >= 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Smallest first coordinate.
    pub x_min: f64,
    /// Largest first coordinate.
    pub x_max: f64,
    /// Smallest second coordinate.
    pub y_min: f64,
    /// Largest second coordinate.
    pub y_max: f64,
    /// Nodes along the first axis.
    pub nx: usize,
    /// Nodes along the second axis.
    pub ny: usize,
}

impl Grid {
    /// The node (i, j): i along x, j along y.
    pub fn node(&self, i: usize, j: usize) -> Vector2<f64> {
        let fx = i as f64 / (self.nx.max(2) - 1) as f64;
        let fy = j as f64 / (self.ny.max(2) - 1) as f64;
        Vector2::new(
            self.x_min + fx * (self.x_max - self.x_min),
            self.y_min + fy * (self.y_max - self.y_min),
        )
    }
}

/// V on every node of a grid, row-major (index j * nx + i); NaN where evaluation failed.
#[derive(Clone, Debug, PartialEq)]
pub struct Landscape {
    /// The grid.
    pub grid: Grid,
    /// V at node (i, j) at index j * nx + i.
    pub values: Vec<f64>,
    /// How many nodes failed to evaluate (stored as NaN).
    pub failures: usize,
}

/// Evaluates V on the grid, rows in parallel. Deterministic: each node is computed independently.
pub fn landscape<V: ValueFunction<2>>(value: &V, grid: &Grid) -> Landscape {
    let values: Vec<f64> = (0..grid.ny)
        .into_par_iter()
        .flat_map_iter(|j| {
            (0..grid.nx).map(move |i| {
                value
                    .evaluate(&grid.node(i, j))
                    .map_or(f64::NAN, |s| s.value)
            })
        })
        .collect();
    let failures = values.iter().filter(|v| v.is_nan()).count();
    Landscape {
        grid: *grid,
        values,
        failures,
    }
}
