//! Panel (c) of Fig. "main": the LPV-DS learned on LASA JShape, nominal (dashed) and filtered
//! (solid) rollouts from demonstration starts over the rollout V landscape with {V = 0}, an
//! obstacle on the demonstrated path (paper, Sec. "LPV-DS"). Needs the LASA dataset; without it
//! the output is skipped with a message.

use super::scenario::{
    attractor_marker, ball_json, compare_rollouts, demonstration_grid, demonstration_run,
    demonstrations_or_skip, grid_json, round9, run_json, value_raster,
};
use super::settings::gains;
use super::Produced;
use crate::plot::{circle, Arrangement, Figure, MapPanel, Panel, PALETTE};
use anyhow::Result;
use ds_learn::{fit_lpvds, LpvSettings};
use ds_models::DynamicalSystem;
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{Horizon, HorizonRule, RolloutSettings, RolloutValue};
use safety_qp::StackedFilter;
use serde_json::json;
use std::path::Path;

/// The obstacle on the bottom of the J (metres), where the demonstrated paths pass.
pub fn obstacle() -> Result<Ball<2>> {
    Ok(Ball::new(Vector2::new(0.009, -0.0195), 0.0025)?)
}

/// Writes `main_c.{png,svg}`, or skips when the dataset cannot be had.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let (demos, dt, file) = match demonstrations_or_skip("JShape", ctx.source, "(c)")? {
        Ok(d) => d,
        Err(skipped) => return Ok(skipped),
    };
    let settings = LpvSettings::default();
    let fit = fit_lpvds(&demos, Vector2::zeros(), &settings, &mut |_| {})?;
    let ds = &fit.ds;
    let ball = obstacle()?;
    let value_settings = RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(1e-3),
    );
    let value = RolloutValue::new(ds, ball, value_settings)?;
    let filter = StackedFilter::new(ds, &value, ball, gains())?;
    let run = demonstration_run(dt, demos[0].positions.len());
    let grid = demonstration_grid(&demos);
    let (mut raster, zero) = value_raster(&value, &grid)?;
    // Saturate the colours at four obstacle radii so the unsafe band shows.
    raster.scale = 4.0 * ball.radius();
    let mut lines = Vec::new();
    let mut markers = vec![attractor_marker(*ds.attractor())];
    let mut per_start = Vec::new();
    for (k, d) in demos.iter().enumerate().filter(|(k, _)| k % 2 == 0) {
        let colour = PALETTE[(k / 2) % PALETTE.len()];
        let (mut numbers, _) = compare_rollouts(
            ds,
            &filter,
            &value,
            ball,
            d.positions[0],
            &run,
            colour,
            10,
            &mut lines,
            &mut markers,
        )?;
        numbers.insert("demonstration".into(), json!(k));
        per_start.push(numbers);
    }
    let figure = Figure {
        size: (660, 940),
        caption: "(c) LPV-DS learned on LASA JShape: nominal (dashed) and filtered (solid)".into(),
        panels: vec![Panel::Map(MapPanel {
            axes: crate::plot::STATE_AXES,
            title: format!(
                "rollout V (K = {}, alpha_L = {:.3} 1/s), {{V = 0}} in black",
                ds.components(),
                ds.certificate().decay_rate()
            ),
            x: (grid.x_min, grid.x_max),
            y: (grid.y_min, grid.y_max),
            background: Some(raster),
            contour: zero,
            obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
            lines,
            markers,
        })],
        arrangement: Arrangement::Row,
    };
    ctx.save(&figure, "main_c")?;
    let c = ds.certificate();
    let results = json!({
        "parameters": {
            "dataset": "LASA JShape (mm converted to m)",
            "file": Path::new(&file).file_name().map(|f| f.to_string_lossy().to_string()),
            "learner": {
                "gmm_max_components": settings.gmm.max_components,
                "seed": settings.gmm.seed,
                "stability_margin": settings.stability_margin,
                "lyapunov_margin": settings.lyapunov_margin,
                "cluster_stride": settings.cluster_stride,
            },
            "components": ds.components(),
            "decay_rate_alpha_l": round9(c.decay_rate()),
            "c1": round9(c.c1()),
            "c2": c.c2().map(round9),
            "obstacle": ball_json(&ball),
            "value_function": "rollout (DOPRI5, variational equation), Lyapunov-level horizon, eta = 1 mm, h_eta cap",
            "filter": "stacked CBF-on-V + CBF-on-h",
            "value_gain_alpha_v": gains().value_gain,
            "safety_gain_alpha_h": gains().safety_gain,
            "run": run_json(&run),
            "grid": grid_json(&grid),
        },
        "starts": per_start,
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}
