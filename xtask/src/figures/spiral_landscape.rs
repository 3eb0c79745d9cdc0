//! The spiral DS's reachability value landscape V(x) with its {V = 0} contour (the background of
//! the paper's Fig. "main" (a) and Fig. "cbf"; Sec. "Spiral DS", Eq. truncated-value).

use super::round9;
use crate::contour::{level_set, GridValues};
use crate::plot::diverging;
use anyhow::{anyhow, Context, Result};
use ds_models::{SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use plotters::prelude::*;
use reach_value::{landscape, ClosedFormSettings, ClosedFormValue, Grid, Landscape};
use serde_json::json;
use std::path::{Path, PathBuf};

/// The setting of the figure: DS, obstacle, value-function settings and grid.
pub struct Setting {
    pub ds: SpiralSettings,
    pub obstacle_centre: Vector2<f64>,
    pub obstacle_radius: f64,
    pub value: ClosedFormSettings,
    pub grid: Grid,
}

impl Setting {
    /// The figure's parameters.
    pub fn paper() -> Self {
        Self {
            ds: SpiralSettings {
                decay_rate: 0.5,
                angular_rate: 2.0,
                attractor: Vector2::zeros(),
            },
            obstacle_centre: Vector2::new(0.0, -1.2),
            obstacle_radius: 0.4,
            value: ClosedFormSettings::default(),
            grid: Grid {
                x_min: -3.0,
                x_max: 3.0,
                y_min: -3.0,
                y_max: 3.0,
                nx: 161,
                ny: 161,
            },
        }
    }
}

/// The landscape and its zero contour for a setting.
pub fn compute(setting: &Setting) -> Result<(Landscape, Vec<[f64; 4]>)> {
    let ds = SpiralDs::new(setting.ds)?;
    let ball = Ball::new(setting.obstacle_centre, setting.obstacle_radius)?;
    let value = ClosedFormValue::new(ds, ball, setting.value)?;
    let land = landscape(&value, &setting.grid);
    if land.failures > 0 {
        return Err(anyhow!("{} grid nodes failed to evaluate", land.failures));
    }
    let g = &setting.grid;
    let zero = level_set(
        &GridValues {
            x0: g.x_min,
            y0: g.y_min,
            dx: (g.x_max - g.x_min) / (g.nx - 1) as f64,
            dy: (g.y_max - g.y_min) / (g.ny - 1) as f64,
            nx: g.nx,
            ny: g.ny,
            values: &land.values,
        },
        0.0,
    );
    Ok((land, zero))
}

/// Writes `spiral_landscape.json` and `spiral_landscape.png` into `out`.
pub fn make(out: &Path) -> Result<Vec<PathBuf>> {
    write(out, &Setting::paper())
}

/// Writes the figure of `setting`.
pub fn write(out: &Path, setting: &Setting) -> Result<Vec<PathBuf>> {
    let (land, zero) = compute(setting)?;
    let g = &setting.grid;
    let h = &setting.value.horizon;
    let json_path = out.join("spiral_landscape.json");
    let doc = json!({
        "figure": "spiral reachability value landscape with {V = 0} (paper Fig. main (a) background)",
        "ds": {
            "type": "spiral",
            "decay_rate_sigma": setting.ds.decay_rate,
            "angular_rate_omega": setting.ds.angular_rate,
            "attractor": [setting.ds.attractor.x, setting.ds.attractor.y],
        },
        "obstacle": {
            "type": "ball",
            "centre": [setting.obstacle_centre.x, setting.obstacle_centre.y],
            "radius": setting.obstacle_radius,
        },
        "value_function": {
            "kind": "closed form",
            "horizon_rule": format!("{:?}", h.rule),
            "eta": h.eta,
            "cap": format!("{:?}", setting.value.cap),
            "grid_intervals": setting.value.grid_intervals,
            "time_tolerance": setting.value.time_tolerance,
        },
        "grid": {
            "x_min": g.x_min, "x_max": g.x_max, "y_min": g.y_min, "y_max": g.y_max,
            "nx": g.nx, "ny": g.ny,
            "layout": "values[j * nx + i] at (x_min + i dx, y_min + j dy)",
        },
        "unsafe_fraction": land.values.iter().filter(|v| **v < 0.0).count() as f64 / land.values.len() as f64,
        "values": land.values.iter().map(|v| round9(*v)).collect::<Vec<_>>(),
        "zero_contour_segments": zero.iter().map(|s| s.map(round9)).collect::<Vec<_>>(),
    });
    std::fs::write(&json_path, serde_json::to_string(&doc)? + "\n")
        .with_context(|| format!("writing {}", json_path.display()))?;

    let png_path = out.join("spiral_landscape.png");
    draw(&png_path, setting, &land, &zero)?;
    Ok(vec![json_path, png_path])
}

fn draw(path: &Path, setting: &Setting, land: &Landscape, zero: &[[f64; 4]]) -> Result<()> {
    let g = &setting.grid;
    let root = BitMapBackend::new(path, (720, 750)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Spiral DS: reachability value V(x), {V = 0} in black",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(48)
        .build_cartesian_2d(g.x_min..g.x_max, g.y_min..g.y_max)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x1 (m)")
        .y_desc("x2 (m)")
        .label_style(("sans-serif", 15))
        .draw()?;
    let scale = land.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (dx, dy) = (
        (g.x_max - g.x_min) / (g.nx - 1) as f64,
        (g.y_max - g.y_min) / (g.ny - 1) as f64,
    );
    chart.draw_series((0..g.ny).flat_map(|j| {
        (0..g.nx).map(move |i| {
            let p = g.node(i, j);
            let v = land.values[j * g.nx + i];
            Rectangle::new(
                [
                    (p.x - dx / 2.0, p.y - dy / 2.0),
                    (p.x + dx / 2.0, p.y + dy / 2.0),
                ],
                diverging(v, scale).filled(),
            )
        })
    }))?;
    chart.draw_series(
        zero.iter()
            .map(|s| PathElement::new(vec![(s[0], s[1]), (s[2], s[3])], BLACK.stroke_width(2))),
    )?;
    let c = setting.obstacle_centre;
    let boundary: Vec<(f64, f64)> = (0..=180)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 180.0;
            (
                c.x + setting.obstacle_radius * a.cos(),
                c.y + setting.obstacle_radius * a.sin(),
            )
        })
        .collect();
    chart.draw_series(std::iter::once(Polygon::new(
        boundary,
        RGBColor(60, 60, 60).mix(0.85).filled(),
    )))?;
    let a = setting.ds.attractor;
    chart.draw_series(std::iter::once(Cross::new(
        (a.x, a.y),
        7,
        BLACK.stroke_width(2),
    )))?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use reach_value::ValueFunction;

    fn small() -> Setting {
        let mut s = Setting::paper();
        s.grid.nx = 41;
        s.grid.ny = 41;
        s
    }

    #[test]
    fn files_are_deterministic_and_the_contour_is_the_zero_level() {
        crate::plot::register_fonts().unwrap();
        let dir = std::env::temp_dir().join(format!("dsreach-xtask-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let setting = small();
        let files = write(&dir, &setting).unwrap();
        let first: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        write(&dir, &setting).unwrap();
        let second: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        assert_eq!(first, second);
        assert_eq!(&first[1][..8], b"\x89PNG\r\n\x1a\n");

        let doc: serde_json::Value = serde_json::from_slice(&first[0]).unwrap();
        let values = doc["values"].as_array().unwrap();
        assert_eq!(values.len(), 41 * 41);
        let value = ClosedFormValue::new(
            SpiralDs::new(setting.ds).unwrap(),
            Ball::new(setting.obstacle_centre, setting.obstacle_radius).unwrap(),
            setting.value,
        )
        .unwrap();
        // Stored values are V at the nodes.
        for (i, j) in [(0, 0), (20, 20), (40, 7), (13, 33)] {
            let v = value.evaluate(&setting.grid.node(i, j)).unwrap().value;
            assert!((values[j * 41 + i].as_f64().unwrap() - v).abs() < 1e-9);
        }
        // Contour points lie on {V = 0} up to the grid's interpolation error (spacing 0.15).
        let segments = doc["zero_contour_segments"].as_array().unwrap();
        assert!(segments.len() > 20);
        for s in segments {
            let s: Vec<f64> = s
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            for p in [Vector2::new(s[0], s[1]), Vector2::new(s[2], s[3])] {
                assert!(value.evaluate(&p).unwrap().value.abs() < 0.08, "{p:?}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
