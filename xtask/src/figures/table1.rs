//! Table I and Fig. "cbf": three filters on the spiral DS from one start, over an obstacle the
//! nominal trajectory grazes (paper, Sec. "Minimum intervention versus local safeguards"); and a
//! sweep of the CBF-on-h gain and of modulation's tail-effect rule (docs/math.md, "Modulation").

use super::scenario::{
    attractor_marker, ball_json, grazing, path, path_json, round9, run_json, run_settings, spiral,
    spiral_json, spiral_settings, value_raster, METRICS,
};
use super::Produced;
use crate::plot::{
    circle, Arrangement, Figure, Line, MapPanel, Marker, MarkerKind, Panel, SeriesPanel, PALETTE,
};
use anyhow::Result;
use closed_loop::{simulate, Metrics, Trace};
use plotters::style::{RGBColor, BLACK};
use reach_value::{ClosedFormSettings, ClosedFormValue, Grid};
use safety_qp::{
    CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, InfeasiblePolicy, ModulationFilter,
    ModulationSettings, Nominal, TailEffect,
};
use serde_json::{json, Map, Value};

/// alpha_V of CBF-on-V and the default alpha_h of CBF-on-h in Table I (1/s).
const VALUE_GAIN: f64 = 1.0;
const SAFETY_GAIN: f64 = 1.0;
/// The CBF-on-h gains of the sweep (1/s).
const SWEEP_GAINS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];
const DURATION: f64 = 12.0;

/// The five Table I numbers of a run.
fn table_row(m: &Metrics) -> Value {
    json!({
        "intervention_rate": round9(m.intervention_rate),
        "total_effort": round9(m.total_effort),
        "peak_correction": round9(m.peak_correction),
        "path_deviation": round9(m.path_deviation),
        "min_h": round9(m.min_safety),
    })
}

/// Every metric of a run (for results.json).
fn all_metrics(m: &Metrics) -> Value {
    json!({
        "intervention_rate": round9(m.intervention_rate),
        "total_effort": round9(m.total_effort),
        "peak_correction": round9(m.peak_correction),
        "path_deviation": round9(m.path_deviation),
        "min_h": round9(m.min_safety),
        "goal_time_s": m.goal_time.map(round9),
        "intervention_lead_s": m.intervention_lead.map(round9),
        "active_fraction": round9(m.active_fraction),
        "boundary_distance": round9(m.boundary_distance),
        "jerk_rms": round9(m.jerk_rms),
    })
}

fn markdown(title: &str, columns: &[&str], rows: &[(&str, Vec<String>)]) -> String {
    let mut s = format!(
        "# {title}\n\n| Metric | {} |\n|---|{}\n",
        columns.join(" | "),
        "---|".repeat(columns.len())
    );
    for (name, cells) in rows {
        s.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
    s
}

fn cell(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v:.3}")
    }
}

/// The three runs of Table I and the nominal one, with their metrics.
pub struct Runs {
    pub nominal: Trace<2>,
    pub runs: Vec<(&'static str, &'static str, Trace<2>, Metrics)>,
}

/// Runs the three filters of Table I.
pub fn runs() -> Result<Runs> {
    let ds = spiral()?;
    let (x0, ball) = grazing(&ds)?;
    let settings = run_settings(DURATION);
    let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings)?;
    let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default())?;
    let on_v = CbfOnV::new(
        &ds,
        &value,
        ball,
        CbfOnVSettings {
            value_gain: VALUE_GAIN,
            infeasible: InfeasiblePolicy::Priority,
        },
    )?;
    let on_h = CbfOnH::new(
        &ds,
        ball,
        CbfOnHSettings {
            safety_gain: SAFETY_GAIN,
        },
    )?;
    let modulation = ModulationFilter::new(
        &ds,
        vec![ball],
        ModulationSettings {
            tail_effect: TailEffect::Removed,
        },
    )?;
    let mut runs = Vec::new();
    for (key, name, trace) in [
        (
            "cbf_on_v",
            "CBF-on-V (ours)",
            simulate(&ds, &on_v, x0, &settings)?,
        ),
        ("cbf_on_h", "CBF-on-h", simulate(&ds, &on_h, x0, &settings)?),
        (
            "modulation",
            "modulation",
            simulate(&ds, &modulation, x0, &settings)?,
        ),
    ] {
        let m = Metrics::of(&trace, &nominal, &METRICS);
        runs.push((key, name, trace, m));
    }
    Ok(Runs { nominal, runs })
}

/// Writes `table1.{md,json}`, `table1_sweep.{md,json}` and `three_filters.{png,svg}`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let ds = spiral()?;
    let (x0, ball) = grazing(&ds)?;
    let settings = run_settings(DURATION);
    let Runs { nominal, runs } = runs()?;
    let clearance = nominal
        .samples
        .iter()
        .map(|s| s.safety)
        .fold(f64::INFINITY, f64::min);

    // Table I.
    let mut table = Map::new();
    let mut details = Map::new();
    for (key, _, _, m) in &runs {
        table.insert(key.to_string(), table_row(m));
        details.insert(key.to_string(), all_metrics(m));
    }
    let metric_rows = |ms: &[&Metrics]| -> Vec<(&'static str, Vec<String>)> {
        vec![
            (
                "Intervention rate",
                ms.iter().map(|m| cell(m.intervention_rate)).collect(),
            ),
            (
                "Total effort",
                ms.iter().map(|m| cell(m.total_effort)).collect(),
            ),
            (
                "Peak correction",
                ms.iter().map(|m| cell(m.peak_correction)).collect(),
            ),
            (
                "Path deviation",
                ms.iter().map(|m| cell(m.path_deviation)).collect(),
            ),
            ("Min h", ms.iter().map(|m| cell(m.min_safety)).collect()),
        ]
    };
    let ms: Vec<&Metrics> = runs.iter().map(|r| &r.3).collect();
    let names: Vec<&str> = runs.iter().map(|r| r.1).collect();
    let mut md = markdown(
        "Table I: filter behaviour on the spiral DS (grazing case)",
        &names,
        &metric_rows(&ms),
    );
    md.push_str(&format!(
        "\nSpiral sigma = 0.5, omega = 2, x0 = (2.5, 0); ball radius 0.3, nominal clearance {:.4} (3% of the radius). \
         alpha_V = {VALUE_GAIN}, alpha_h = {SAFETY_GAIN}, modulation with the tail-effect rule (no radial compression when moving away). \
         RK4, step 0.01 s, 12 s. Intervention: ||u|| > 1e-6. Units: m, s.\n",
        clearance
    ));
    ctx.write("table1.md", md)?;
    ctx.write(
        "table1.json",
        serde_json::to_string_pretty(&Value::Object(table))? + "\n",
    )?;

    // The sweep.
    let mut sweep_runs: Vec<(String, Metrics)> = Vec::new();
    for gain in SWEEP_GAINS {
        let f = CbfOnH::new(&ds, ball, CbfOnHSettings { safety_gain: gain })?;
        let t = simulate(&ds, &f, x0, &settings)?;
        sweep_runs.push((
            format!("CBF-on-h, alpha_h = {gain}"),
            Metrics::of(&t, &nominal, &METRICS),
        ));
    }
    for (tail, name) in [
        (TailEffect::Removed, "modulation, tail-effect rule"),
        (TailEffect::Present, "modulation, no tail-effect rule"),
    ] {
        let f = ModulationFilter::new(&ds, vec![ball], ModulationSettings { tail_effect: tail })?;
        let t = simulate(&ds, &f, x0, &settings)?;
        sweep_runs.push((name.to_string(), Metrics::of(&t, &nominal, &METRICS)));
    }
    let sweep_ms: Vec<&Metrics> = sweep_runs.iter().map(|r| &r.1).collect();
    let sweep_names: Vec<&str> = sweep_runs.iter().map(|r| r.0.as_str()).collect();
    let mut md = markdown(
        "Table I sweep: CBF-on-h gain and modulation's tail-effect rule",
        &sweep_names,
        &metric_rows(&sweep_ms),
    );
    md.push_str("\nSame case as Table I. CBF-on-h intervenes earlier and longer as alpha_h shrinks; without the tail-effect rule modulation corrects at every step (docs/math.md, \"Modulation\").\n");
    ctx.write("table1_sweep.md", md)?;
    let sweep_value: Map<String, Value> = sweep_runs
        .iter()
        .map(|(n, m)| (n.clone(), all_metrics(m)))
        .collect();
    ctx.write(
        "table1_sweep.json",
        serde_json::to_string_pretty(&Value::Object(sweep_value.clone()))? + "\n",
    )?;

    // The figure: trajectories over the V landscape, and ||u(t)||.
    let grid = Grid {
        x_min: -3.0,
        x_max: 3.0,
        y_min: -3.0,
        y_max: 3.0,
        nx: 121,
        ny: 121,
    };
    let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default())?;
    let (raster, zero) = value_raster(&value, &grid)?;
    let mut lines = Vec::new();
    let mut series = Vec::new();
    for (k, (_, name, trace, _)) in runs.iter().enumerate() {
        lines.push(path(trace, PALETTE[k], false, Some(name)));
        series.push(Line {
            points: trace
                .samples
                .iter()
                .map(|s| (s.time, s.correction.norm()))
                .collect(),
            colour: PALETTE[k],
            width: 2,
            dashed: false,
            label: Some(name.to_string()),
        });
    }
    // The nominal last, dashed, so it shows on top of CBF-on-V (which coincides with it).
    lines.push(path(&nominal, RGBColor(40, 40, 40), true, Some("nominal")));
    let peak = runs.iter().map(|r| r.3.peak_correction).fold(0.0, f64::max);
    let figure = Figure {
        size: (760, 1040),
        caption: "Three filters on the spiral DS, nominal trajectory grazing the obstacle".into(),
        panels: vec![
            Panel::Map(MapPanel {
                title: "over V(x) with {V = 0}; CBF-on-V coincides with the nominal".into(),
                x: (grid.x_min, grid.x_max),
                y: (grid.y_min, grid.y_max),
                background: Some(raster),
                contour: zero,
                obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
                lines,
                markers: vec![
                    attractor_marker(spiral_settings().attractor),
                    Marker {
                        at: (x0.x, x0.y),
                        kind: MarkerKind::Dot,
                        colour: BLACK,
                        size: 4,
                    },
                ],
            }),
            Panel::Series(SeriesPanel {
                title: "correction magnitude ||u(t)||".into(),
                x_label: "t (s)".into(),
                y_label: "||u|| (m/s)".into(),
                x: (0.0, DURATION),
                y: (0.0, peak * 1.1 + 1e-3),
                lines: series,
            }),
        ],
        arrangement: Arrangement::Column(vec![72, 28]),
    };
    ctx.save(&figure, "three_filters")?;

    let results = json!({
        "parameters": {
            "ds": spiral_json(&spiral_settings()),
            "initial_state": [x0.x, x0.y],
            "obstacle": ball_json(&ball),
            "nominal_clearance": round9(clearance),
            "value_gain_alpha_v": VALUE_GAIN,
            "safety_gain_alpha_h": SAFETY_GAIN,
            "modulation": "reference point at the centre, tail-effect rule on",
            "value_function": "closed form, Lyapunov-level horizon, eta = 0.01, h_eta cap",
            "run": run_json(&settings),
            "intervention_threshold": METRICS.intervention_threshold,
            "boundary_band": METRICS.boundary_band,
            "sweep_gains_alpha_h": SWEEP_GAINS,
        },
        "table1": Value::Object(details),
        "sweep": Value::Object(sweep_value),
        "paths": runs.iter().map(|(k, _, t, _)| (k.to_string(), path_json(t, 20))).collect::<Map<String, Value>>(),
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    /// The paper's claim on the grazing case: CBF-on-V never intervenes, the baselines do.
    #[test]
    fn cbf_on_v_never_intervenes_while_the_baselines_do() {
        let r = super::runs().unwrap();
        let rate = |key: &str| {
            r.runs
                .iter()
                .find(|x| x.0 == key)
                .unwrap()
                .3
                .intervention_rate
        };
        assert_eq!(rate("cbf_on_v"), 0.0);
        assert!(rate("cbf_on_h") > 0.0);
        assert!(rate("modulation") > 0.0);
        for (_, _, _, m) in &r.runs {
            assert!(m.min_safety > 0.0);
        }
    }
}
