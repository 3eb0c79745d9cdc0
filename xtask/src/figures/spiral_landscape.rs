//! The spiral DS's reachability value landscape V(x) with its {V = 0} contour (the background of
//! the paper's Fig. "main" (a) and Fig. "cbf"; Sec. "Spiral DS", Eq. truncated-value).

use super::scenario::{
    attractor_marker, ball_json, round9, spiral, spiral_json, spiral_settings, value_raster,
};
use super::Produced;
use crate::plot::{circle, Arrangement, Figure, MapPanel, Panel};
use anyhow::Result;
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, Grid};
use serde_json::json;

/// The figure's grid.
pub fn grid(n: usize) -> Grid {
    Grid {
        x_min: -3.0,
        x_max: 3.0,
        y_min: -3.0,
        y_max: 3.0,
        nx: n,
        ny: n,
    }
}

/// The figure's obstacle.
pub fn obstacle() -> Result<Ball<2>> {
    Ok(Ball::new(Vector2::new(0.0, -1.2), 0.4)?)
}

/// The files of the output.
pub const FILES: &[&str] = &[
    "spiral_landscape.json",
    "spiral_landscape.png",
    "spiral_landscape.svg",
];

/// Writes `spiral_landscape.json`, `.png` and `.svg`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    write(ctx, 161)
}

/// The figure on an n x n grid.
pub fn write(ctx: &mut super::Context<'_>, n: usize) -> Result<Produced> {
    let ball = obstacle()?;
    let settings = ClosedFormSettings::default();
    let value = ClosedFormValue::new(spiral()?, ball, settings)?;
    let g = grid(n);
    let (raster, zero) = value_raster(&value, &g)?;
    let unsafe_fraction =
        raster.values.iter().filter(|v| **v < 0.0).count() as f64 / raster.values.len() as f64;
    let parameters = json!({
        "ds": spiral_json(&spiral_settings()),
        "obstacle": ball_json(&ball),
        "value_function": {
            "kind": "closed form",
            "horizon_rule": format!("{:?}", settings.horizon.rule),
            "eta": settings.horizon.eta,
            "cap": format!("{:?}", settings.cap),
            "grid_intervals": settings.grid_intervals,
            "time_tolerance": settings.time_tolerance,
            "value_tolerance": settings.value_tolerance,
            "max_refinements": settings.max_refinements,
        },
        "grid": {"x_min": g.x_min, "x_max": g.x_max, "y_min": g.y_min, "y_max": g.y_max, "nx": g.nx, "ny": g.ny},
    });
    let doc = json!({
        "figure": "spiral reachability value landscape with {V = 0} (paper Fig. main (a) background)",
        "parameters": parameters,
        "layout": "values[j * nx + i] at (x_min + i dx, y_min + j dy)",
        "unsafe_fraction": round9(unsafe_fraction),
        "values": raster.values.iter().map(|v| round9(*v)).collect::<Vec<_>>(),
        "zero_contour_segments": zero.iter().map(|s| s.map(round9)).collect::<Vec<_>>(),
    });
    ctx.write("spiral_landscape.json", serde_json::to_string(&doc)? + "\n")?;
    let figure = Figure {
        size: (720, 760),
        caption: "Spiral DS: reachability value V(x), {V = 0} in black".into(),
        panels: vec![Panel::Map(MapPanel {
            axes: crate::plot::STATE_AXES,
            title: "red: V < 0 (the nominal rollout enters the obstacle)".into(),
            x: (g.x_min, g.x_max),
            y: (g.y_min, g.y_max),
            background: Some(raster),
            contour: zero,
            obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
            lines: vec![],
            markers: vec![attractor_marker(spiral_settings().attractor)],
        })],
        arrangement: Arrangement::Row,
    };
    ctx.save(&figure, "spiral_landscape")?;
    Ok(Produced {
        results: json!({"parameters": parameters, "unsafe_fraction": round9(unsafe_fraction)}),
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use reach_value::ValueFunction;

    #[test]
    fn files_are_deterministic_and_the_contour_is_the_zero_level() {
        crate::plot::register_fonts().unwrap();
        let dir = std::env::temp_dir().join(format!("dsreach-xtask-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let source = datasets::Source::from_env();
        let written = |dir: &std::path::Path| {
            let mut ctx = crate::figures::Context::new(dir, &source, false, FILES);
            write(&mut ctx, 41).unwrap();
            ctx.commit().unwrap()
        };
        let files = written(&dir);
        let first: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        assert_eq!(written(&dir), files);
        let second: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        assert_eq!(first, second);
        assert_eq!(&first[1][..8], b"\x89PNG\r\n\x1a\n");
        assert!(std::str::from_utf8(&first[2]).unwrap().starts_with("<svg"));

        let doc: serde_json::Value = serde_json::from_slice(&first[0]).unwrap();
        let values = doc["values"].as_array().unwrap();
        assert_eq!(values.len(), 41 * 41);
        let value = ClosedFormValue::new(
            spiral().unwrap(),
            obstacle().unwrap(),
            ClosedFormSettings::default(),
        )
        .unwrap();
        for (i, j) in [(0, 0), (20, 20), (40, 7), (13, 33)] {
            let v = value.evaluate(&grid(41).node(i, j)).unwrap().value;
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
