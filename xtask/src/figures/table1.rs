//! Table I and Fig. "cbf": three filters on the spiral DS from one start, over an obstacle the
//! nominal trajectory grazes (paper, Sec. "Minimum intervention versus local safeguards"), in the
//! setting chosen by the search of [`super::table1_search`], modulation with M = I while moving
//! away; and, in the setting used before the search, a sweep of the CBF-on-h gain and of
//! modulation's three tail-effect behaviours (docs/math.md, "Modulation").

use super::scenario::{
    attractor_marker, ball_json, path, path_json, round9, run_json, spiral_json, value_raster,
};
use super::table1_search::{
    numbers, orderings_hold, searched, Scenario, SearchResult, GRID, NUMBER_NAMES, PAPER,
    TABLE_TAIL_EFFECT, VALUE_GAIN,
};
use super::Produced;
use crate::plot::{
    circle, Arrangement, Figure, Line, MapPanel, Marker, MarkerKind, Panel, SeriesPanel, PALETTE,
};
use anyhow::Result;
use closed_loop::{simulate, Metrics, Trace};
use plotters::style::{RGBColor, BLACK};
use reach_value::Grid;
use safety_qp::{ModulationFilter, ModulationSettings, Nominal, TailEffect};
use serde_json::{json, Map, Value};

/// The CBF-on-h gains of the sweep (1/s).
const SWEEP_GAINS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];
/// Table I's numbers within this fraction of the paper's count as reproduced.
pub const TOLERANCE: f64 = 0.25;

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

impl Runs {
    /// The metrics of the run `key` (cbf_on_v, cbf_on_h or modulation).
    pub fn metrics(&self, key: &str) -> Option<&Metrics> {
        self.runs.iter().find(|r| r.0 == key).map(|r| &r.3)
    }
}

/// Runs the three filters of Table I in `scenario`, modulation with `tail_effect`.
pub fn runs(scenario: &Scenario, tail_effect: TailEffect) -> Result<Runs> {
    let ds = scenario.spiral()?;
    let ball = scenario.obstacle(&ds)?;
    let x0 = scenario.start();
    let settings = scenario.run_settings();
    let metric_settings = scenario.metric_settings();
    let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings)?;
    let value = scenario.value(&ds, ball)?;
    let on_v = scenario.cbf_on_v(&ds, &value, ball)?;
    let on_h = scenario.cbf_on_h(&ds, ball)?;
    let modulation = ModulationFilter::new(
        &ds,
        vec![ball],
        ModulationSettings::default().with_tail_effect(tail_effect),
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
        let m = Metrics::of(&trace, &nominal, &metric_settings);
        runs.push((key, name, trace, m));
    }
    Ok(Runs { nominal, runs })
}

/// The metric rows of a table.
fn metric_rows(ms: &[&Metrics]) -> Vec<(&'static str, Vec<String>)> {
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
}

/// A sentence describing a scenario.
fn describe(s: &Scenario, clearance: f64) -> String {
    format!(
        "Spiral sigma = {} 1/s, omega = {} rad/s, x0 = ({}, 0); ball radius {} whose surface is {}% of the radius from the point the nominal reaches at t = {} s, outer side (nominal min h {:.4}). \
         alpha_V = {VALUE_GAIN}, alpha_h = {}, eta = {}. RK4, step 0.01 s, {} s. Intervention: ||u|| > {:e}. Units: m, s.",
        s.decay_rate,
        s.angular_rate,
        s.start_radius,
        s.obstacle_radius,
        s.clearance * 100.0,
        s.grazing_time,
        clearance,
        s.safety_gain,
        s.eta,
        s.duration,
        s.intervention_threshold,
    )
}

/// The side-by-side table "paper / ours" and the search's summary.
fn comparison(ours: &[[f64; 4]; 2], cbf_on_v_rate: f64) -> String {
    let names = [
        "Intervention rate",
        "Total effort",
        "Peak correction",
        "Path deviation",
    ];
    let mut s = String::from(
        "\n## Paper / ours\n\n| Metric | CBF-on-h paper | CBF-on-h ours | error | modulation paper | modulation ours | error |\n|---|---|---|---|---|---|---|\n",
    );
    let err = |o: f64, p: f64| {
        let e = (100.0 * (o - p) / p).round();
        if e == 0.0 {
            "0%".to_string()
        } else {
            format!("{e:+.0}%")
        }
    };
    for (k, name) in names.iter().enumerate() {
        s.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {} |\n",
            cell(PAPER[0][k]),
            cell(ours[0][k]),
            err(ours[0][k], PAPER[0][k]),
            cell(PAPER[1][k]),
            cell(ours[1][k]),
            err(ours[1][k], PAPER[1][k]),
        ));
    }
    s.push_str(&format!(
        "\nCBF-on-V intervention rate: paper 0 (never activates), ours {}.\n",
        cell(cbf_on_v_rate)
    ));
    s
}
/// The search's summary and the numbers more than [`TOLERANCE`] from the paper's, with why.
fn search_summary(found: &SearchResult, ours: &[[f64; 4]; 2]) -> String {
    let mut s = format!(
        "\n## How the setting was chosen\n\n\
         The paper does not give the spiral rates, the start, the obstacle's radius and clearance, alpha_h, eta, the duration or the intervention threshold. \
         They were chosen by a grid search over {} settings (grid in `results.json`, key `table1.search.grid`) for the one whose eight numbers above come nearest the paper's, \
         the distance being the sum of the relative errors |ours - paper| / paper; admissible settings keep min h > 0 for the nominal and both baselines and satisfy the paper's three orderings \
         (CBF-on-h rate < modulation rate, CBF-on-h deviation > modulation deviation, CBF-on-h peak > modulation peak), \
         and the result is the nearest for which CBF-on-V intervenes exactly 0. \
         {} settings were admissible; the nearest has distance {:.3} (mean relative error {:.1}%). \
         Modulation is `TailEffect::{:?}` (M = I while f . n >= 0, the paper's sentence; docs/math.md, \"Modulation\").\n",
        found.evaluated,
        found.admissible,
        found.best.distance,
        100.0 * found.best.distance / 8.0,
        TABLE_TAIL_EFFECT,
    );
    let misses: Vec<String> = (0..2)
        .flat_map(|row| (0..4).map(move |k| (row, k)))
        .filter(|&(row, k)| (ours[row][k] - PAPER[row][k]).abs() > TOLERANCE * PAPER[row][k])
        .map(|(row, k)| {
            format!(
                "{} {} ({} vs {})",
                ["CBF-on-h", "modulation"][row],
                NUMBER_NAMES[k].replace('_', " "),
                cell(ours[row][k]),
                cell(PAPER[row][k])
            )
        })
        .collect();
    if misses.is_empty() {
        s.push_str(&format!(
            "\nEvery number is within {:.0}% of the paper's.\n",
            100.0 * TOLERANCE
        ));
    } else {
        s.push_str(&format!(
            "\nMore than {:.0}% from the paper's (the nearest the grid reaches): {}.\n",
            100.0 * TOLERANCE,
            misses.join(", ")
        ));
    }
    s
}

/// Why Fig. "cbf" in the searched setting does not look as the paper describes it, with the
/// nearest setting that does.
fn figure_note(found: &SearchResult, first: [Option<f64>; 2]) -> String {
    let when = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("at t = {t:.2} s"));
    let mut s = format!(
        "\n## Fig. \"cbf\" and the paper's description\n\n\
         The paper describes CBF-on-h as a spike close to the obstacle and modulation as engaging from afar. \
         In the setting above CBF-on-h first corrects {} and modulation {}{}. \
         The paper's orderings and its numbers are not reachable together with its description here, for a reason of geometry: \
         for a ball with the reference point at its centre, modulation's correction while approaching is exactly ||u|| = ||f|| / Gamma with Gamma = 1 + h, \
         while CBF-on-h's is ||u|| = max(0, -f . n - alpha_h h) <= |f . n|. \
         CBF-on-h's peak exceeds modulation's only where the flow heads almost straight at the obstacle at a moderate h; \
         on a nominal path that grazes, that is near the start when the obstacle is close to it, and there both engage at once. \
         Where CBF-on-h is off at the start, modulation has already corrected at |f| / Gamma for longer and deflects the path further, so its peak and its deviation exceed CBF-on-h's.",
        when(first[0]),
        when(first[1]),
        if first == [Some(0.0), Some(0.0)] {
            ": the obstacle is close to the start and the flow points at it"
        } else {
            ""
        },
    );
    match &found.described {
        Some(c) => {
            let [h, m] = c.numbers;
            s.push_str(&format!(
                " The nearest setting of the grid in which CBF-on-h is off at the start and modulation engages before it \
                 (sigma = {}, omega = {}, x0 = ({}, 0), R = {}, clearance {}% of R, grazing at {} s, alpha_h = {}, {} s, eps = {:e}) has distance {:.3}: \
                 CBF-on-h rate {}, effort {}, peak {}, deviation {}; modulation rate {}, effort {}, peak {}, deviation {}; the paper's orderings {}.\n",
                c.scenario.decay_rate,
                c.scenario.angular_rate,
                c.scenario.start_radius,
                c.scenario.obstacle_radius,
                100.0 * c.scenario.clearance,
                c.scenario.grazing_time,
                c.scenario.safety_gain,
                c.scenario.duration,
                c.scenario.intervention_threshold,
                c.distance,
                cell(h[0]),
                cell(h[1]),
                cell(h[2]),
                cell(h[3]),
                cell(m[0]),
                cell(m[1]),
                cell(m[2]),
                cell(m[3]),
                if orderings_hold(&c.numbers) {
                    "hold"
                } else {
                    "do not all hold"
                },
            ));
        }
        None => s.push_str(" No setting of the grid has CBF-on-h off at the start with modulation engaging before it.\n"),
    }
    s
}

/// Writes `table1.{md,json}`, `table1_sweep.{md,json}` and `three_filters.{png,svg}`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let found = searched(ctx.progress)?;
    let scenario = found.best.scenario;
    let table = runs(&scenario, TABLE_TAIL_EFFECT)?;
    let ds = scenario.spiral()?;
    let ball = scenario.obstacle(&ds)?;
    let x0 = scenario.start();
    let settings = scenario.run_settings();
    let clearance = table.nominal.min_safety();
    let metric = |key: &str| {
        table
            .metrics(key)
            .ok_or_else(|| anyhow::anyhow!("Table I has no run {key}"))
    };
    let ours = numbers(metric("cbf_on_h")?, metric("modulation")?);
    let on_v_rate = metric("cbf_on_v")?.intervention_rate;

    // Table I.
    let mut table_json = Map::new();
    let mut details = Map::new();
    for (key, _, _, m) in &table.runs {
        table_json.insert(key.to_string(), table_row(m));
        details.insert(key.to_string(), all_metrics(m));
    }
    let ms: Vec<&Metrics> = table.runs.iter().map(|r| &r.3).collect();
    let names: Vec<&str> = table.runs.iter().map(|r| r.1).collect();
    let mut md = markdown(
        "Table I: filter behaviour on the spiral DS (grazing case)",
        &names,
        &metric_rows(&ms),
    );
    md.push('\n');
    md.push_str(&describe(&scenario, clearance));
    md.push('\n');
    md.push_str(&comparison(&ours, on_v_rate));
    md.push_str(&search_summary(found, &ours));
    let first = |key: &str| {
        table
            .runs
            .iter()
            .find(|r| r.0 == key)
            .and_then(|r| r.2.first_intervention(scenario.intervention_threshold))
    };
    md.push_str(&figure_note(
        found,
        [first("cbf_on_h"), first("modulation")],
    ));
    md.push_str("\nThe setting Table I used before the search (a fast spiral, alpha_h = 1, eps = 1e-6) is kept as the variant of `table1_sweep.md`.\n");
    ctx.write("table1.md", md)?;
    ctx.write(
        "table1.json",
        serde_json::to_string_pretty(&Value::Object(table_json))? + "\n",
    )?;

    // The sweep, on the fast variant.
    let fast = Scenario::FAST;
    let fast_ds = fast.spiral()?;
    let fast_ball = fast.obstacle(&fast_ds)?;
    let fast_settings = fast.run_settings();
    let fast_metrics = fast.metric_settings();
    let fast_nominal = simulate(
        &fast_ds,
        &Nominal::new(&fast_ds, fast_ball),
        fast.start(),
        &fast_settings,
    )?;
    let mut sweep_runs: Vec<(String, Metrics)> = Vec::new();
    for gain in SWEEP_GAINS {
        let s = Scenario {
            safety_gain: gain,
            ..fast
        };
        let t = simulate(
            &fast_ds,
            &s.cbf_on_h(&fast_ds, fast_ball)?,
            fast.start(),
            &fast_settings,
        )?;
        sweep_runs.push((
            format!("CBF-on-h, alpha_h = {gain}"),
            Metrics::of(&t, &fast_nominal, &fast_metrics),
        ));
    }
    for (tail, name) in [
        (TailEffect::Unmodulated, "modulation, M = I moving away"),
        (TailEffect::Removed, "modulation, tail-effect rule"),
        (TailEffect::Present, "modulation, no tail-effect rule"),
    ] {
        let f = ModulationFilter::new(
            &fast_ds,
            vec![fast_ball],
            ModulationSettings::default().with_tail_effect(tail),
        )?;
        let t = simulate(&fast_ds, &f, fast.start(), &fast_settings)?;
        sweep_runs.push((
            name.to_string(),
            Metrics::of(&t, &fast_nominal, &fast_metrics),
        ));
    }
    let sweep_ms: Vec<&Metrics> = sweep_runs.iter().map(|r| &r.1).collect();
    let sweep_names: Vec<&str> = sweep_runs.iter().map(|r| r.0.as_str()).collect();
    let mut md = markdown(
        "Table I sweep: CBF-on-h gain and modulation's three tail-effect behaviours (fast variant)",
        &sweep_names,
        &metric_rows(&sweep_ms),
    );
    md.push('\n');
    md.push_str(&describe(&fast, fast_nominal.min_safety()));
    md.push_str(
        "\n\nThe setting Table I used before the search. The spiral is fast here (|f| about 3 m/s where it grazes), so with alpha_h = 1 CBF-on-h engages long before the obstacle, \
         and intervenes earlier and longer as alpha_h shrinks. Modulation with the library's two behaviours (`Present`, `Removed`) corrects at every step: \
         the tangential stretch stays on while moving away; with `Unmodulated` (M = I while f . n >= 0) it corrects only while approaching (docs/math.md, \"Modulation\").\n",
    );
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
    let half = 1.2 * scenario.start_radius;
    let grid = Grid {
        x_min: -half,
        x_max: half,
        y_min: -half,
        y_max: half,
        nx: 121,
        ny: 121,
    };
    let value = scenario.value(&ds, ball)?;
    let (raster, zero) = value_raster(&value, &grid)?;
    let mut lines = Vec::new();
    let mut series = Vec::new();
    for (k, (_, name, trace, _)) in table.runs.iter().enumerate() {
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
    lines.push(path(
        &table.nominal,
        RGBColor(40, 40, 40),
        true,
        Some("nominal"),
    ));
    let peak = table
        .runs
        .iter()
        .map(|r| r.3.peak_correction)
        .fold(0.0, f64::max);
    let figure = Figure {
        size: (710, 1040),
        caption: "Three filters on the spiral DS, nominal trajectory grazing the obstacle".into(),
        panels: vec![
            Panel::Map(MapPanel {
                axes: crate::plot::STATE_AXES,
                title: "over V(x) with {V = 0}; CBF-on-V coincides with the nominal".into(),
                x: (grid.x_min, grid.x_max),
                y: (grid.y_min, grid.y_max),
                background: Some(raster),
                contour: zero,
                obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
                lines,
                markers: vec![
                    attractor_marker(scenario.spiral_settings().attractor),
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
                x: (0.0, scenario.duration),
                y: (0.0, peak * 1.1 + 1e-3),
                lines: series,
            }),
        ],
        arrangement: Arrangement::Column(vec![72, 28]),
    };
    ctx.save(&figure, "three_filters")?;

    let results = json!({
        "parameters": {
            "ds": spiral_json(&scenario.spiral_settings()),
            "setting": scenario.json(),
            "initial_state": [x0.x, x0.y],
            "obstacle": ball_json(&ball),
            "nominal_clearance": round9(clearance),
            "value_gain_alpha_v": VALUE_GAIN,
            "modulation": format!("reference point at the centre, TailEffect::{TABLE_TAIL_EFFECT:?} (M = I while f . n >= 0)"),
            "value_function": format!("closed form, Lyapunov-level horizon, eta = {}, h_eta cap", scenario.eta),
            "run": run_json(&settings),
            "intervention_threshold": scenario.intervention_threshold,
            "boundary_band": scenario.metric_settings().boundary_band,
            "sweep_setting": fast.json(),
            "sweep_gains_alpha_h": SWEEP_GAINS,
        },
        "search": found.json(&GRID),
        "table1": Value::Object(details),
        "sweep": Value::Object(sweep_value),
        "paths": table.runs.iter().map(|(k, _, t, _)| (k.to_string(), path_json(t, 20))).collect::<Map<String, Value>>(),
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::figures::table1_search::{
        cbf_on_v_rate, distance, orderings_hold, search, SearchGrid,
    };
    use geometry::ModulationGeometry;

    fn table() -> (&'static SearchResult, Runs) {
        let found = searched(false).unwrap();
        let runs = runs(&found.best.scenario, TABLE_TAIL_EFFECT).unwrap();
        (found, runs)
    }

    fn row(r: &Runs, key: &str) -> [f64; 4] {
        let m = r.metrics(key).unwrap();
        [
            m.intervention_rate,
            m.total_effort,
            m.peak_correction,
            m.path_deviation,
        ]
    }

    /// Table I as the paper prints it: CBF-on-V never intervenes, every number of the baselines
    /// within 25% of the paper's, and the paper's three orderings.
    #[test]
    fn table1_is_near_the_papers_numbers_and_keeps_its_orderings() {
        let (found, r) = table();
        assert_eq!(r.metrics("cbf_on_v").unwrap().intervention_rate, 0.0);
        for (_, _, _, m) in &r.runs {
            assert!(m.min_safety > 0.0);
        }
        let (h, m) = (row(&r, "cbf_on_h"), row(&r, "modulation"));
        // The direct runs give the numbers the search computed from prefixes of longer runs.
        for (ours, searched) in [h, m]
            .iter()
            .flatten()
            .zip(found.best.numbers.iter().flatten())
        {
            assert!(
                (ours - searched).abs() <= 1e-12 * ours.abs().max(1.0),
                "{ours} vs {searched}"
            );
        }
        assert!(
            h[0] < m[0],
            "CBF-on-h rate {} not below modulation's {}",
            h[0],
            m[0]
        );
        assert!(
            h[3] > m[3],
            "CBF-on-h deviation {} not above modulation's {}",
            h[3],
            m[3]
        );
        assert!(
            h[2] > m[2],
            "CBF-on-h peak {} not above modulation's {}",
            h[2],
            m[2]
        );
        for (ours, paper) in [h, m].iter().zip(PAPER) {
            for k in 0..4 {
                let relative = (ours[k] - paper[k]).abs() / paper[k];
                assert!(
                    relative <= TOLERANCE,
                    "{}: {} vs the paper's {} ({:.0}%)",
                    NUMBER_NAMES[k],
                    ours[k],
                    paper[k],
                    100.0 * relative
                );
            }
        }
    }

    /// Modulation in Table I corrects exactly where the flow points toward the obstacle.
    #[test]
    fn table1_modulation_corrects_only_while_approaching() {
        let (found, r) = table();
        let ds = found.best.scenario.spiral().unwrap();
        let ball = found.best.scenario.obstacle(&ds).unwrap();
        let trace = &r.runs.iter().find(|x| x.0 == "modulation").unwrap().2;
        let (mut approaching, mut away) = (0, 0);
        for s in &trace.samples {
            let outward = s.nominal.dot(&ball.normal(&s.state));
            if outward >= 0.0 {
                assert_eq!(
                    s.correction,
                    nalgebra::Vector2::zeros(),
                    "at t = {}",
                    s.time
                );
                away += 1;
            } else {
                // For a ball with the reference point at its centre, ||u|| = ||f|| / Gamma with
                // Gamma = 1 + h (the claim of table1.md).
                let expected = s.nominal.norm() / (1.0 + s.safety);
                assert!(
                    (s.correction.norm() - expected).abs() <= 1e-12 * expected.max(1.0),
                    "at t = {}: {} vs {expected}",
                    s.time,
                    s.correction.norm()
                );
                approaching += 1;
            }
        }
        assert!(approaching > 0 && away > 0);
    }

    /// The search returns the nearest admissible setting of its grid, checked on a small grid by
    /// recomputing every ranked setting's numbers from direct runs.
    #[test]
    fn search_returns_the_nearest_admissible_setting() {
        let grid = SearchGrid {
            decay_rate: &[0.5],
            angular_rate: &[0.6, 2.0],
            start_radius: &[0.75],
            obstacle_radius: &[0.075],
            clearance: &[0.1],
            grazing_time: &[0.4],
            safety_gain: &[0.25, 4.0],
            eta: &[0.01],
            duration: &[10.0, 20.0],
            intervention_threshold: &[1e-6, 2e-3],
        };
        let found = search(&grid, false).unwrap();
        assert_eq!(found.evaluated, grid.settings());
        assert!(found.admissible >= found.ranked.len() && !found.ranked.is_empty());
        for pair in found.ranked.windows(2) {
            assert!(pair[0].distance <= pair[1].distance);
        }
        assert_eq!(found.best.distance, found.ranked[0].distance);
        assert_eq!(cbf_on_v_rate(&found.best.scenario).unwrap(), 0.0);
        for c in &found.ranked {
            let r = runs(&c.scenario, TABLE_TAIL_EFFECT).unwrap();
            let ours = [row(&r, "cbf_on_h"), row(&r, "modulation")];
            assert!(orderings_hold(&ours));
            assert!((distance(&ours) - c.distance).abs() < 1e-9);
        }
    }

    /// The fast variant (Table I's setting before the search): CBF-on-V never intervenes, the
    /// baselines do, and of modulation's three behaviours only `Unmodulated` ever leaves f alone.
    #[test]
    fn fast_variant_cbf_on_v_never_intervenes_while_the_baselines_do() {
        for tail in [
            TailEffect::Present,
            TailEffect::Removed,
            TailEffect::Unmodulated,
        ] {
            let r = runs(&Scenario::FAST, tail).unwrap();
            let rate = |key: &str| r.metrics(key).unwrap().intervention_rate;
            assert_eq!(rate("cbf_on_v"), 0.0);
            assert!(rate("cbf_on_h") > 0.0);
            assert!(rate("modulation") > 0.0);
            assert_eq!(
                rate("modulation") < 1.0,
                tail == TailEffect::Unmodulated,
                "{tail:?}"
            );
            for (_, _, _, m) in &r.runs {
                assert!(m.min_safety > 0.0);
            }
        }
    }
}
