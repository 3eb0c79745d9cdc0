//! Panels (d)-(e) of Fig. "main": the diffeomorphic latent-space DS learned on LASA JShape
//! (paper, Sec. "Latent-Space DS"). (d) the latent space: the straight nominal rollouts to the
//! origin, the sound latent disc of the obstacle (the pushed obstacle boundary inside it) and
//! {V = 0}; (e) task space: V(psi(x)), the obstacle, nominal (dashed) and filtered (solid)
//! rollouts from the four demonstration starts of panel (c). The filter is the stacked CBF-on-V +
//! CBF-on-h on V(psi(x)) in task space (docs/math.md, "Latent filter"). The weights come from
//! `fixtures/models/latent_jshape.json` (made by `cargo xtask train-latent`, see its README);
//! `--retrain` trains afresh. Needs the dataset; without it the output is skipped with a message.

use super::main_c::obstacle;
use super::scenario::{
    attractor_marker, ball_json, demonstration_grid, demonstration_run, demonstrations_or_skip,
    grid_json, metrics, raster, round9, run_json, value_raster,
};
use super::settings::gains;
use super::Produced;
use crate::plot::{
    circle, Arrangement, Figure, Line, MapPanel, Marker, MarkerKind, Panel, PALETTE,
};
use anyhow::{Context as _, Result};
use closed_loop::{simulate, Metrics, Trace};
use ds_learn::LatentSettings;
use ds_models::{DynamicalSystem, LatentDs, LatentDsParameters};
use geometry::SafetyFunction;
use nalgebra::Vector2;
use plotters::style::{RGBColor, BLACK};
use reach_value::{landscape, Grid, LatentObstacleSettings, LatentValue, ValueFunction};
use safety_qp::{Nominal, StackedFilter};
use serde_json::json;
use std::path::{Path, PathBuf};

/// The most points a drawn path keeps (the SVG stays small).
const MAX_LINE_POINTS: usize = 200;

/// The committed latent-DS weights.
pub fn fixture() -> PathBuf {
    crate::workspace_root().join("fixtures/models/latent_jshape.json")
}

/// The grid grown to equal spans in x and y (the panels' plot areas are about square, so the
/// figure is drawn to scale: equal axis units).
fn square(grid: &Grid) -> Grid {
    let (cx, cy) = (
        0.5 * (grid.x_min + grid.x_max),
        0.5 * (grid.y_min + grid.y_max),
    );
    let half = 0.5 * (grid.x_max - grid.x_min).max(grid.y_max - grid.y_min);
    Grid {
        x_min: cx - half,
        x_max: cx + half,
        y_min: cy - half,
        y_max: cy + half,
        ..*grid
    }
}

/// At most [`MAX_LINE_POINTS`] points of a path, the last one kept.
fn thin(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let stride = points.len().div_ceil(MAX_LINE_POINTS).max(1);
    let mut out: Vec<_> = points.iter().copied().step_by(stride).collect();
    if let (Some(last), Some(kept)) = (points.last(), out.last()) {
        if last != kept {
            out.push(*last);
        }
    }
    out
}

fn line(points: Vec<(f64, f64)>, colour: RGBColor, dashed: bool) -> Line {
    Line {
        points: thin(&points),
        colour,
        width: 2,
        dashed,
        label: None,
    }
}

fn states(trace: &Trace<2>) -> Vec<Vector2<f64>> {
    trace.samples.iter().map(|s| s.state).collect()
}

fn read_fixture(path: &Path) -> Result<LatentDsParameters> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// The share of grid nodes outside the obstacle whose exact rollout (psi^-1 of the latent segment,
/// 2000 samples) stays clear of it but which V calls unsafe, and the number of false-safe nodes
/// (V >= 0 but the rollout enters: must be 0).
fn conservativeness(
    value: &LatentValue,
    ds: &LatentDs,
    grid: &Grid,
) -> Result<(f64, usize, usize)> {
    let ball = obstacle()?;
    let psi = ds.bijection();
    let (mut safe, mut called_unsafe, mut false_safe) = (0usize, 0usize, 0usize);
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let x = Vector2::new(
                grid.x_min + (grid.x_max - grid.x_min) * i as f64 / (grid.nx - 1) as f64,
                grid.y_min + (grid.y_max - grid.y_min) * j as f64 / (grid.ny - 1) as f64,
            );
            if ball.value(&x) < 0.0 {
                continue;
            }
            let y0 = psi.forward(&x);
            let lowest = (0..=2000)
                .map(|k| ball.value(&psi.inverse(&(y0 * (1.0 - k as f64 / 2000.0)))))
                .fold(f64::INFINITY, f64::min);
            let v = value.evaluate(&x)?.value;
            if lowest > 0.0 {
                safe += 1;
                if v < 0.0 {
                    called_unsafe += 1;
                }
            } else if v >= 0.0 {
                false_safe += 1;
            }
        }
    }
    Ok((called_unsafe as f64 / safe.max(1) as f64, safe, false_safe))
}

/// Writes `main_de.{png,svg}` (and with `--retrain` the weights `main_de_latent.json`), or skips
/// when the dataset cannot be had.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let (demos, dt, file) = match demonstrations_or_skip("JShape", ctx.source, "(d)-(e)")? {
        Ok(d) => d,
        Err(skipped) => return Ok(skipped),
    };
    let parameters = if ctx.retrain {
        let fit = ds_learn::fit_latent_ds(
            &demos,
            Vector2::zeros(),
            &LatentSettings::default(),
            &mut |p| {
                if ctx.progress && p.iteration % 500 == 0 {
                    eprintln!("  latent DS: step {} loss {:.3e}", p.iteration, p.loss);
                }
            },
        )?;
        ctx.write(
            "main_de_latent.json",
            serde_json::to_string(&fit.parameters)? + "\n",
        )?;
        fit.parameters
    } else {
        read_fixture(&fixture())?
    };
    let ds = LatentDs::new(parameters)?;
    let ball = obstacle()?;
    let settings = LatentObstacleSettings::default();
    let value = LatentValue::new(ds.clone(), ball, &settings)?;
    let disc = value.certificate().circle;
    let filter = StackedFilter::new(&ds, &value, ball, gains())?;
    let psi = ds.bijection();
    let run = demonstration_run(dt, demos[0].positions.len());

    // (e) task space.
    let grid = square(&demonstration_grid(&demos));
    let (mut task_raster, task_zero) = value_raster(&value, &grid)?;
    task_raster.scale = 4.0 * ball.radius();
    // (d) latent space: the pushed demonstrations, the disc and the origin, padded by 15%.
    let pushed: Vec<Vector2<f64>> = demos
        .iter()
        .flat_map(|d| d.positions.iter().map(|p| psi.forward(p)))
        .collect();
    let (mut lo, mut hi) = (
        disc.centre.add_scalar(-disc.radius),
        disc.centre.add_scalar(disc.radius),
    );
    for y in pushed.iter().chain(std::iter::once(&Vector2::zeros())) {
        lo = lo.inf(y);
        hi = hi.sup(y);
    }
    let pad = 0.15 * (hi - lo).max();
    let latent_grid = square(&Grid {
        x_min: lo.x - pad,
        x_max: hi.x + pad,
        y_min: lo.y - pad,
        y_max: hi.y + pad,
        nx: 61,
        ny: 61,
    });
    let latent = landscape(value.certificate(), &latent_grid);
    if latent.failures > 0 {
        anyhow::bail!("{} latent grid nodes failed to evaluate", latent.failures);
    }
    let (mut latent_raster, latent_zero) = raster(&latent_grid, latent.values);
    latent_raster.scale = disc.radius;

    let (mut task_lines, mut latent_lines) = (Vec::new(), Vec::new());
    let mut task_markers = vec![attractor_marker(*ds.attractor())];
    let mut latent_markers = vec![attractor_marker(Vector2::zeros())];
    let mut per_start = Vec::new();
    for (k, d) in demos.iter().enumerate().filter(|(k, _)| k % 2 == 0) {
        let colour = PALETTE[(k / 2) % PALETTE.len()];
        let x0 = d.positions[0];
        let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &run)?;
        let filtered = simulate(&ds, &filter, x0, &run)?;
        let m = Metrics::of(&filtered, &nominal, &metrics());
        for (trace, dashed) in [(&nominal, true), (&filtered, false)] {
            task_lines.push(line(
                states(trace).iter().map(|s| (s.x, s.y)).collect(),
                colour,
                dashed,
            ));
        }
        let y0 = psi.forward(&x0);
        // The nominal latent rollout is the straight segment to the origin.
        latent_lines.push(line(vec![(y0.x, y0.y), (0.0, 0.0)], colour, true));
        latent_lines.push(line(
            states(&filtered)
                .iter()
                .map(|s| {
                    let y = psi.forward(s);
                    (y.x, y.y)
                })
                .collect(),
            colour,
            false,
        ));
        for (markers, at) in [(&mut task_markers, x0), (&mut latent_markers, y0)] {
            markers.push(Marker {
                at: (at.x, at.y),
                kind: MarkerKind::Dot,
                colour,
                size: 5,
            });
        }
        let nominal_min_h = nominal
            .samples
            .iter()
            .map(|s| s.safety)
            .fold(f64::INFINITY, f64::min);
        per_start.push(json!({
            "demonstration": k,
            "start": [round9(x0.x), round9(x0.y)],
            "latent_start": [round9(y0.x), round9(y0.y)],
            "value_at_start": round9(value.evaluate(&x0)?.value),
            "nominal_min_h": round9(nominal_min_h),
            "filtered_min_h": round9(m.min_safety),
            "intervention_rate": round9(m.intervention_rate),
            "filtered_reached_goal": m.goal_time.is_some(),
        }));
    }
    // The pushed obstacle boundary, inside the disc.
    let boundary: Vec<(f64, f64)> = circle((ball.centre().x, ball.centre().y), ball.radius())
        .into_iter()
        .map(|(x, y)| {
            let p = psi.forward(&Vector2::new(x, y));
            (p.x, p.y)
        })
        .collect();
    latent_lines.push(Line {
        points: boundary,
        colour: BLACK,
        width: 1,
        dashed: false,
        label: None,
    });
    let (share, safe_nodes, false_safe) = conservativeness(&value, &ds, &grid)?;
    let figure = Figure {
        size: (1440, 780),
        caption:
            "(d)-(e) latent-space DS learned on LASA JShape: nominal (dashed) and filtered (solid)"
                .into(),
        panels: vec![
            Panel::Map(MapPanel {
                axes: crate::plot::STATE_AXES,
                title: "(d) latent space: straight rollouts, latent disc, {V = 0}".into(),
                x: (latent_grid.x_min, latent_grid.x_max),
                y: (latent_grid.y_min, latent_grid.y_max),
                background: Some(latent_raster),
                contour: latent_zero,
                obstacles: vec![circle((disc.centre.x, disc.centre.y), disc.radius)],
                lines: latent_lines,
                markers: latent_markers,
            }),
            Panel::Map(MapPanel {
                axes: crate::plot::STATE_AXES,
                title: "(e) task space: V(psi(x)), {V = 0} in black".into(),
                x: (grid.x_min, grid.x_max),
                y: (grid.y_min, grid.y_max),
                background: Some(task_raster),
                contour: task_zero,
                obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
                lines: task_lines,
                markers: task_markers,
            }),
        ],
        arrangement: Arrangement::Row,
    };
    ctx.save(&figure, "main_de")?;
    let b = ds.parameters();
    let results = json!({
        "parameters": {
            "dataset": "LASA JShape (mm converted to m)",
            "file": Path::new(&file).file_name().map(|f| f.to_string_lossy().to_string()),
            "weights": if ctx.retrain { "retrained (main_de_latent.json)" } else { "fixtures/models/latent_jshape.json" },
            "coupling_layers": b.bijection.layers.len(),
            "features_per_layer": b.bijection.layers.first().map(|l| l.frequencies.len()),
            "latent_dynamics": "unit-speed radial decay y_dot = -y / ||y||",
            "obstacle": ball_json(&ball),
            "boundary_samples": settings.boundary_samples,
            "latent_disc": {
                "centre": [round9(disc.centre.x), round9(disc.centre.y)],
                "radius": round9(disc.radius),
                "sample_radius": round9(disc.sample_radius),
                "inflation": round9(disc.inflation),
            },
            "value_function": "closed form in latent space, V(psi(x)) with J_psi^T grad in task space",
            "filter": "stacked CBF-on-V + CBF-on-h, in task space on V(psi(x))",
            "value_gain_alpha_v": gains().value_gain,
            "safety_gain_alpha_h": gains().safety_gain,
            "run": run_json(&run),
            "grid": grid_json(&grid),
            "latent_grid": grid_json(&latent_grid),
        },
        "grid_check": {
            "safe_nodes": safe_nodes,
            "safe_but_v_negative_share": round9(share),
            "false_safe_nodes": false_safe,
        },
        "starts": per_start,
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}
