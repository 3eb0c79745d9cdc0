//! Fig. "saddle": head-on approach of a star-shaped obstacle under modulation, CBF-on-h and the
//! stacked CBF-on-V + hard CBF-on-h (paper, Sec. "Saddle Point Removal").

use super::scenario::{path_json, raster, round9, run_json};
use super::settings::{gains, SAFETY_GAIN};
use super::Produced;
use crate::plot::{Arrangement, Figure, Line, MapPanel, Marker, MarkerKind, Panel};
use anyhow::Result;
use closed_loop::{simulate, RunOutcome, RunSettings, Trace};
use ds_models::LinearDs;
use geometry::{Flower, SafetyFunction, StarShape};
use nalgebra::{Matrix2, Vector2};
use plotters::style::RGBColor;
use reach_value::{ClosedFormSettings, ClosedFormValue, Grid};
use safety_qp::{
    CbfOnH, CbfOnHSettings, ModulationFilter, ModulationSettings, SafetyFilter, StackedFilter,
    TailEffect,
};
use serde_json::{json, Map, Value};

/// The star: centre (3, 0), r(phi) = 1 + 0.3 cos(4 (phi - pi/4)), so a notch faces the
/// incoming flow along the x axis.
pub fn star() -> Result<StarShape> {
    Ok(StarShape::flower(
        Vector2::new(3.0, 0.0),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: std::f64::consts::FRAC_PI_4,
        },
    )?)
}

/// f(x) = -(x - x*), x* = 0.
pub fn ds() -> Result<LinearDs<2>> {
    Ok(LinearDs::new(-Matrix2::identity(), Vector2::zeros())?)
}

/// Far starts behind the obstacle and starts on its surface along the head-on arc.
pub fn starts(star: &StarShape) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let far = (0..9)
        .map(|k| Vector2::new(6.5, -2.0 + 0.5 * k as f64))
        .collect();
    let surface = (0..9)
        .map(|k| star.boundary_point((-40.0 + 10.0 * k as f64).to_radians()))
        .collect();
    (far, surface)
}

fn settings() -> RunSettings {
    RunSettings::default()
        .with_step(0.005)
        .with_duration(30.0)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-2)
}

/// One method's runs.
pub struct MethodRuns {
    pub key: &'static str,
    pub title: &'static str,
    pub traces: Vec<Trace<2>>,
    pub reached: usize,
    pub trapped: usize,
    pub min_h: f64,
}

fn run_all(
    key: &'static str,
    title: &'static str,
    filter: &dyn SafetyFilter<2>,
    starts: &[Vector2<f64>],
    star: &StarShape,
) -> Result<MethodRuns> {
    let ds = ds()?;
    let mut traces = Vec::new();
    let (mut reached, mut trapped, mut min_h) = (0, 0, f64::INFINITY);
    for x0 in starts {
        let t = simulate(&ds, filter, *x0, &settings())?;
        for s in &t.samples {
            min_h = min_h.min(star.value(&s.state));
        }
        if matches!(t.outcome, RunOutcome::Reached { .. }) {
            reached += 1;
        } else {
            trapped += 1;
        }
        traces.push(t);
    }
    Ok(MethodRuns {
        key,
        title,
        traces,
        reached,
        trapped,
        min_h,
    })
}

/// The three methods' runs from every start.
pub fn runs() -> Result<Vec<MethodRuns>> {
    let (ds, star) = (ds()?, star()?);
    let (far, surface) = starts(&star);
    let all: Vec<Vector2<f64>> = far.iter().chain(&surface).copied().collect();
    let modulation = ModulationFilter::new(
        &ds,
        vec![star],
        ModulationSettings::default().with_tail_effect(TailEffect::Removed),
    )?;
    let on_h = CbfOnH::new(
        &ds,
        star,
        CbfOnHSettings::default().with_safety_gain(SAFETY_GAIN),
    )?;
    let value = ClosedFormValue::new(&ds, star, ClosedFormSettings::default())?;
    let stacked = StackedFilter::new(&ds, &value, star, gains())?;
    Ok(vec![
        run_all(
            "modulation",
            "(a) reference modulation",
            &modulation,
            &all,
            &star,
        )?,
        run_all("cbf_on_h", "(b) CBF-on-h", &on_h, &all, &star)?,
        run_all(
            "stacked",
            "(c) stacked CBF-on-V + hard CBF-on-h (ours)",
            &stacked,
            &all,
            &star,
        )?,
    ])
}

/// Writes `headon.{md,json}` and `headon.{png,svg}`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let star = star()?;
    let (far, surface) = starts(&star);
    let methods = runs()?;
    let grid = Grid {
        x_min: -0.5,
        x_max: 7.0,
        y_min: -2.75,
        y_max: 2.75,
        nx: 151,
        ny: 111,
    };
    let h_values: Vec<f64> = (0..grid.ny)
        .flat_map(|j| (0..grid.nx).map(move |i| (i, j)))
        .map(|(i, j)| star.value(&grid.node(i, j)).clamp(-1.0, 1.0))
        .collect();
    // The same background for the three panels: {h = 0} traced once.
    let (mut background, zero) = raster(&grid, h_values);
    background.scale = 1.0;
    let mut panels = Vec::new();
    let mut table = Map::new();
    let mut details = Map::new();
    for m in &methods {
        let mut lines = Vec::new();
        let mut markers = Vec::new();
        let mut equilibria: Vec<(f64, f64)> = Vec::new();
        for t in &m.traces {
            let reached = matches!(t.outcome, RunOutcome::Reached { .. });
            let colour = if reached {
                RGBColor(0, 120, 120)
            } else {
                RGBColor(200, 20, 30)
            };
            lines.push(Line {
                points: t.samples.iter().map(|s| (s.state.x, s.state.y)).collect(),
                colour,
                width: 2,
                dashed: false,
                label: None,
            });
            if let (false, Some(end)) = (reached, t.final_state()) {
                let p = (
                    (end.x * 100.0).round() / 100.0,
                    (end.y * 100.0).round() / 100.0,
                );
                if !equilibria.contains(&p) {
                    equilibria.push(p);
                }
            }
        }
        for x in &far {
            markers.push(Marker {
                at: (x.x, x.y),
                kind: MarkerKind::Dot,
                colour: RGBColor(20, 20, 20),
                size: 4,
            });
        }
        for x in &surface {
            markers.push(Marker {
                at: (x.x, x.y),
                kind: MarkerKind::Triangle,
                colour: RGBColor(20, 20, 20),
                size: 6,
            });
        }
        for p in &equilibria {
            markers.push(Marker {
                at: *p,
                kind: MarkerKind::Cross,
                colour: RGBColor(0, 0, 0),
                size: 8,
            });
        }
        markers.push(Marker {
            at: (0.0, 0.0),
            kind: MarkerKind::Goal,
            colour: RGBColor(0, 0, 0),
            size: 6,
        });
        panels.push(Panel::Map(MapPanel {
            axes: crate::plot::STATE_AXES,
            title: format!("{}: {} reached, {} trapped", m.title, m.reached, m.trapped),
            x: (grid.x_min, grid.x_max),
            y: (grid.y_min, grid.y_max),
            background: Some(background.clone()),
            contour: zero.clone(),
            obstacles: vec![],
            lines,
            markers,
        }));
        table.insert(
            m.key.into(),
            json!({"reached": m.reached, "trapped": m.trapped, "min_h": round9(m.min_h)}),
        );
        details.insert(
            m.key.into(),
            json!({
                "reached": m.reached,
                "trapped": m.trapped,
                "min_h": round9(m.min_h),
                "spurious_equilibria": equilibria.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
                "outcomes": m.traces.iter().map(|t| format!("{:?}", t.outcome)).collect::<Vec<_>>(),
                "paths": m.traces.iter().map(|t| path_json(t, 50)).collect::<Vec<_>>(),
            }),
        );
    }
    let figure = Figure {
        size: (1560, 460),
        caption: "Head-on approach of a star obstacle: background h (red inside), dots far starts, triangles surface starts, x spurious equilibria, gold goal".into(),
        panels,
        arrangement: Arrangement::Row,
    };
    let mut md = String::from("# Head-on behaviour on a star obstacle\n\n| Method | reached | trapped | min h |\n|---|---|---|---|\n");
    for m in &methods {
        // Surface starts lie on {h = 0}, so min h is 0 up to the integration error.
        md.push_str(&format!(
            "| {} | {} | {} | {:.2e} |\n",
            m.title, m.reached, m.trapped, m.min_h
        ));
    }
    md.push_str(&format!(
        "\nf(x) = -x; star centre (3, 0), r(phi) = 1 + 0.3 cos(4 (phi - pi/4)) (a notch faces the flow), h = radial margin (Gamma - 1 outside). \
         {} far starts at x1 = 6.5 and {} starts on the surface at phi = -40..40 degrees. alpha_h = 1, alpha_V = 1; modulation with the tail-effect rule. \
         RK4, step 0.005 s, up to 30 s; reached = within 0.05 of the goal, otherwise trapped.\n",
        far.len(),
        surface.len()
    ));
    ctx.write("headon.md", md)?;
    ctx.write(
        "headon.json",
        serde_json::to_string_pretty(&Value::Object(table))? + "\n",
    )?;
    ctx.save(&figure, "headon")?;
    let results = json!({
        "parameters": {
            "ds": {"type": "linear", "A": [[-1.0, 0.0], [0.0, -1.0]], "attractor": [0.0, 0.0]},
            "obstacle": {"type": "flower star", "centre": [3.0, 0.0], "mean_radius": 1.0, "amplitude": 0.3, "lobes": 4, "orientation_rad": std::f64::consts::FRAC_PI_4},
            "far_starts": far.iter().map(|x| [x.x, x.y]).collect::<Vec<_>>(),
            "surface_starts": surface.iter().map(|x| [round9(x.x), round9(x.y)]).collect::<Vec<_>>(),
            "value_gain_alpha_v": gains().value_gain,
            "safety_gain_alpha_h": gains().safety_gain,
            "modulation": "reference point at the centre, tail-effect rule on",
            "run": run_json(&settings()),
        },
        "methods": Value::Object(details),
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    /// The paper's claim on the star: the stacked filter traps no trajectory and keeps h >= 0,
    /// each baseline traps some.
    #[test]
    fn stacked_filter_traps_nothing_and_each_baseline_traps_some() {
        let runs = super::runs().unwrap();
        for m in &runs {
            match m.key {
                "stacked" => {
                    assert_eq!(m.trapped, 0, "stacked trapped {}", m.trapped);
                    assert!(m.min_h >= -1e-6, "stacked min h {}", m.min_h);
                }
                _ => assert!(m.trapped > 0, "{} trapped none", m.key),
            }
        }
    }
}
