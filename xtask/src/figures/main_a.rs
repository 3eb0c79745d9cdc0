//! Panel (a) of Fig. "main": the spiral DS with closed-form V, nominal (dashed) and filtered
//! (solid) rollouts from several starts over the V landscape with {V = 0}.

use super::scenario::{
    attractor_marker, ball_json, compare_rollouts, round9, run_json, run_settings, spiral,
    spiral_json, spiral_settings, value_raster,
};
use super::settings::gains;
use super::spiral_landscape::{grid, obstacle};
use super::Produced;
use crate::plot::{circle, Arrangement, Figure, MapPanel, Panel, PALETTE};
use anyhow::Result;
use ds_models::DynamicalSystem;
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue};
use safety_qp::StackedFilter;
use serde_json::json;

/// Starts on the circle of radius 2.8: two whose nominal rollout hits the obstacle (V < 0) and
/// one that is nominally safe.
pub fn starts() -> Vec<Vector2<f64>> {
    [75.0f64, 135.0, 315.0]
        .iter()
        .map(|d| Vector2::new(2.8 * d.to_radians().cos(), 2.8 * d.to_radians().sin()))
        .collect()
}

/// Writes `main_a.{png,svg}`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let ds = spiral()?;
    let ball = obstacle()?;
    let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default())?;
    let filter = StackedFilter::new(&ds, &value, ball, gains())?;
    let settings = run_settings(12.0);
    let g = grid(121);
    let (raster, zero) = value_raster(&value, &g)?;
    let mut lines = Vec::new();
    let mut markers = vec![attractor_marker(*ds.attractor())];
    let mut per_start = Vec::new();
    for (k, x0) in starts().iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let (mut numbers, m) = compare_rollouts(
            &ds,
            &filter,
            &value,
            ball,
            *x0,
            &settings,
            colour,
            20,
            &mut lines,
            &mut markers,
        )?;
        numbers.insert("total_effort".into(), json!(round9(m.total_effort)));
        numbers.insert("goal_time_s".into(), json!(m.goal_time.map(round9)));
        per_start.push(numbers);
    }
    let figure = Figure {
        size: (720, 760),
        caption: "(a) Spiral DS, closed-form V: nominal (dashed) and filtered (solid)".into(),
        panels: vec![Panel::Map(MapPanel {
            axes: crate::plot::STATE_AXES,
            title: "stacked CBF-on-V + CBF-on-h over V(x), {V = 0} in black".into(),
            x: (g.x_min, g.x_max),
            y: (g.y_min, g.y_max),
            background: Some(raster),
            contour: zero,
            obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
            lines,
            markers,
        })],
        arrangement: Arrangement::Row,
    };
    ctx.save(&figure, "main_a")?;
    let results = json!({
        "parameters": {
            "ds": spiral_json(&spiral_settings()),
            "obstacle": ball_json(&ball),
            "filter": "stacked CBF-on-V + CBF-on-h (the project's default; CBF-on-V alone can collide from V < 0)",
            "value_gain_alpha_v": gains().value_gain,
            "safety_gain_alpha_h": gains().safety_gain,
            "run": run_json(&settings),
        },
        "starts": per_start,
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}
