//! Small helpers the figures share (their settings are in `settings.rs`) to turn runs and landscapes into plot data.

use crate::contour::level_set;
use crate::plot::{Line, Marker, MarkerKind, Raster};
use anyhow::{anyhow, Result};
use closed_loop::{Comparison, Metrics, RunSettings, Trace};
use ds_models::{DynamicalSystem, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use plotters::style::{RGBColor, BLACK};
use reach_value::{landscape, Grid, ValueFunction};
use safety_qp::SafetyFilter;
use serde_json::{json, Map, Value};

pub use super::settings::{demonstration_run, metrics, run_settings, spiral_settings};
use super::Produced;

/// The spiral DS.
pub fn spiral() -> Result<SpiralDs> {
    Ok(SpiralDs::new(spiral_settings())?)
}

/// Rounds to 1e-9 so JSON files stay small and identical across runs.
pub fn round9(v: f64) -> f64 {
    (v * 1e9).round() / 1e9
}

/// A value landscape as a raster and its zero contour.
pub fn value_raster(value: &impl ValueFunction<2>, grid: &Grid) -> Result<(Raster, Vec<[f64; 4]>)> {
    let land = landscape(value, grid);
    if land.failures > 0 {
        return Err(anyhow!("{} grid nodes failed to evaluate", land.failures));
    }
    Ok(raster(grid, land.values))
}

/// A raster of values on `grid` and its zero contour.
pub fn raster(grid: &Grid, values: Vec<f64>) -> (Raster, Vec<[f64; 4]>) {
    let zero = level_set(grid, &values, 0.0);
    let scale = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (
        Raster {
            grid: *grid,
            values,
            scale,
        },
        zero,
    )
}

/// The path of a run as a plot line.
pub fn path(trace: &Trace<2>, colour: RGBColor, dashed: bool, label: Option<&str>) -> Line {
    Line {
        points: trace
            .samples
            .iter()
            .map(|s| (s.state.x, s.state.y))
            .collect(),
        colour,
        width: 2,
        dashed,
        label: label.map(str::to_string),
    }
}

/// The path of a run as JSON [[x, y], ...], every `stride`-th sample.
pub fn path_json(trace: &Trace<2>, stride: usize) -> Value {
    json!(trace
        .samples
        .iter()
        .step_by(stride.max(1))
        .map(|s| [round9(s.state.x), round9(s.state.y)])
        .collect::<Vec<_>>())
}

/// The settings of a spiral as JSON.
pub fn spiral_json(s: &SpiralSettings) -> Value {
    json!({
        "type": "spiral",
        "decay_rate_sigma": s.decay_rate,
        "angular_rate_omega": s.angular_rate,
        "attractor": [s.attractor.x, s.attractor.y],
    })
}

/// A ball as JSON.
pub fn ball_json(b: &Ball<2>) -> Value {
    json!({"type": "ball", "centre": [round9(b.centre().x), round9(b.centre().y)], "radius": b.radius()})
}

/// Run settings as JSON.
pub fn run_json(r: &RunSettings) -> Value {
    json!({
        "integrator": "RK4, filter at every stage",
        "step_s": r.step,
        "duration_s": r.duration,
        "goal_tolerance": r.goal_tolerance,
        "stop_at_goal": r.stop_at_goal,
        "stall_speed": r.stall_speed,
    })
}

/// The attractor's marker of the state-space figures.
pub fn attractor_marker(at: Vector2<f64>) -> Marker {
    Marker {
        at: (at.x, at.y),
        kind: MarkerKind::Cross,
        colour: BLACK,
        size: 7,
    }
}

/// The nominal (dashed) and filtered (solid) runs from `x0` (`closed_loop::Comparison`), drawn in
/// one colour: their lines and the start marker are appended, and the per-start numbers (JSON, every `path_stride`-th sample of
/// the filtered path) and the filtered run's metrics are returned.
#[allow(clippy::too_many_arguments)]
pub fn compare_rollouts(
    ds: &dyn DynamicalSystem<2>,
    filter: &dyn SafetyFilter<2>,
    value: &dyn ValueFunction<2>,
    ball: Ball<2>,
    x0: Vector2<f64>,
    run: &RunSettings,
    colour: RGBColor,
    path_stride: usize,
    lines: &mut Vec<Line>,
    markers: &mut Vec<Marker>,
) -> Result<(Map<String, Value>, Metrics)> {
    let Comparison {
        nominal,
        filtered,
        metrics: m,
    } = Comparison::run(ds, filter, ball, x0, run, &metrics())?;
    lines.push(path(&nominal, colour, true, None));
    lines.push(path(&filtered, colour, false, None));
    markers.push(Marker {
        at: (x0.x, x0.y),
        kind: MarkerKind::Dot,
        colour,
        size: 5,
    });
    let numbers = json!({
        "start": [round9(x0.x), round9(x0.y)],
        "value_at_start": round9(value.evaluate(&x0)?.value),
        "nominal_min_h": round9(nominal.min_safety()),
        "filtered_min_h": round9(m.min_safety),
        "intervention_rate": round9(m.intervention_rate),
        "filtered_path": path_json(&filtered, path_stride),
    });
    match numbers {
        Value::Object(map) => Ok((map, m)),
        _ => Err(anyhow!("per-start numbers are not a JSON object")),
    }
}

/// A LASA shape's demonstrations, their sampling interval (s) and the file read.
pub type Demonstrations = (Vec<ds_learn::Trajectory>, f64, String);

/// The demonstrations of a LASA shape for a panel, or (inner `Err`) the `Produced` that skips the
/// panel, with the reason, when the dataset is not available (not in the data folder or the cache,
/// and no download). Any other failure, such as a corrupt file, is an error.
pub fn demonstrations_or_skip(
    shape: &str,
    source: &datasets::Source,
    panel: &str,
) -> Result<std::result::Result<Demonstrations, Produced>> {
    match crate::learn::demonstrations(shape, source) {
        Ok(d) => Ok(Ok(d)),
        Err(e @ datasets::Error::Unavailable { .. }) => Ok(Err(Produced {
            results: json!({}),
            skipped: Some(format!(
                "LASA {shape} is not available, panel {panel} not regenerated: {e}"
            )),
        })),
        Err(e) => Err(anyhow!(e).context(format!("LASA {shape} for panel {panel}"))),
    }
}

/// The map of a LASA panel: the demonstrations' bounding box padded by 15%, 61 x 61 nodes.
pub fn demonstration_grid(demos: &[ds_learn::Trajectory]) -> Grid {
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for p in demos.iter().flat_map(|d| &d.positions) {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let pad = 0.15 * (hi - lo).max();
    Grid {
        x_min: lo.x - pad,
        x_max: hi.x + pad,
        y_min: lo.y - pad,
        y_max: hi.y + pad,
        nx: 61,
        ny: 61,
    }
}

/// The grid of a panel as JSON.
pub fn grid_json(grid: &Grid) -> Value {
    json!({"x_min": round9(grid.x_min), "x_max": round9(grid.x_max), "y_min": round9(grid.y_min), "y_max": round9(grid.y_max), "nx": grid.nx, "ny": grid.ny})
}
