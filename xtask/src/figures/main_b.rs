//! Panel (b) of Fig. "main" and the Neural ODE tables (paper, Sec. "Neural ODE"): the stable
//! Neural ODE learned on LASA JShape, the learned value network V_theta with its {V_theta = 0}
//! boundary, four initial conditions (three with V(x0) < 0, one with V(x0) >= 0), nominal
//! (dashed) and filtered (solid) rollouts; V_theta against the exact rollout V on a held-out grid;
//! the last-layer projection (Eqs. node-clf, node-cbf) against the additive filters.
//!
//! The weights come from `fixtures/models/` (made by `cargo xtask train-node`, see its README);
//! `--retrain` trains both networks afresh. The dataset is needed for the demonstrations and the
//! reproduction metrics; without it the output is skipped with a message.

use super::main_c::obstacle;
use super::scenario::{
    attractor_marker, ball_json, compare_rollouts, demonstration_grid, demonstration_run,
    demonstrations_or_skip, grid_json, metrics, raster, round9, run_json,
};
use super::settings::{gains, SLACK_WEIGHT};
use super::Produced;
use crate::plot::{circle, Arrangement, Figure, MapPanel, Panel, PALETTE};
use anyhow::{Context as _, Result};
use closed_loop::{lyapunov_residual, simulate, Metrics};
use ds_learn::evaluation::evaluate;
use ds_learn::{
    fit_stable_node, fit_value_network, NodeSettings, Trajectory, ValueAccuracy, ValueNetSettings,
    ValueTargets,
};
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{DynamicalSystem, StableNode, StableNodeParameters};
use geometry::SafetyFunction;
use nalgebra::Vector2;
use reach_value::{
    landscape, Grid, Horizon, HorizonRule, LearnedValue, RolloutSettings, RolloutValue,
    ValueFunction,
};
use safety_qp::{
    InfeasiblePolicy, LastLayerFilter, LastLayerSettings, LyapunovSlackFilter,
    LyapunovSlackSettings, SafetyFilter, StackedFilter,
};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The committed NODE weights.
pub fn node_fixture() -> PathBuf {
    crate::workspace_root().join("fixtures/models/node_jshape.json")
}

/// The committed value-network weights.
pub fn value_fixture() -> PathBuf {
    crate::workspace_root().join("fixtures/models/value_jshape.json")
}

/// The exact value through the NODE: rollout V, Lyapunov-level horizon (l = min V_L on the
/// 1 mm sphere), h_eta cap, Dormand-Prince at rtol 1e-6 / atol 1e-9 m.
pub fn exact_settings() -> RolloutSettings {
    RolloutSettings::default()
        .with_horizon(
            Horizon::default()
                .with_rule(HorizonRule::LyapunovLevel)
                .with_eta(1e-3),
        )
        .with_relative_tolerance(1e-6)
        .with_absolute_tolerance(1e-9)
        .with_samples_per_step(2)
}

/// The training grid of V_theta: 40 x 40 nodes over the map, and the held-out grid: 41 x 41
/// nodes inset by a third of a training cell, so no held-out node is a training node.
fn value_grids(map: &Grid) -> (Grid, Grid) {
    let train = Grid {
        nx: 40,
        ny: 40,
        ..*map
    };
    let dx = (map.x_max - map.x_min) / 39.0 / 3.0;
    let dy = (map.y_max - map.y_min) / 39.0 / 3.0;
    let held_out = Grid {
        x_min: map.x_min + dx,
        x_max: map.x_max - dx,
        y_min: map.y_min + dy,
        y_max: map.y_max - dy,
        nx: 41,
        ny: 41,
    };
    (train, held_out)
}

fn nodes(grid: &Grid) -> Vec<Vector2<f64>> {
    let mut out = Vec::with_capacity(grid.nx * grid.ny);
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            out.push(Vector2::new(
                grid.x_min + (grid.x_max - grid.x_min) * i as f64 / (grid.nx - 1) as f64,
                grid.y_min + (grid.y_max - grid.y_min) * j as f64 / (grid.ny - 1) as f64,
            ));
        }
    }
    out
}

/// The exact V on a grid (in parallel), failing on any node that does not evaluate.
fn exact_on(value: &impl ValueFunction<2>, grid: &Grid) -> Result<Vec<f64>> {
    let land = landscape(value, grid);
    anyhow::ensure!(land.failures == 0, "{} grid nodes failed", land.failures);
    Ok(land.values)
}

/// Trains V_theta on the exact rollout targets over the training grid.
pub fn train_value(
    ds: &StableNode<2>,
    demos: &[Trajectory],
    settings: &ValueNetSettings,
    progress: bool,
) -> Result<ValueNetwork<2>> {
    let ball = obstacle()?;
    let exact = RolloutValue::new(ds, ball, exact_settings())?;
    let (train, _) = value_grids(&demonstration_grid(demos));
    let started = std::time::Instant::now();
    // Clipped above one obstacle radius (`ValueTargets`: the filter is inactive there either
    // way), which spends the network's capacity on the {V = 0} boundary.
    let states = nodes(&train);
    let targets = ValueTargets::clipped(states, &exact_on(&exact, &train)?, target_ceiling(&ball))?;
    if progress {
        eprintln!(
            "  value targets: {} exact rollout values in {:.1} s",
            targets.targets.len(),
            started.elapsed().as_secs_f64()
        );
    }
    let fit = fit_value_network(&targets.states, &targets.targets, settings, &mut |p| {
        if progress && p.iteration % 1000 == 0 {
            eprintln!("  value network: step {} loss {:.3e}", p.iteration, p.loss);
        }
    })?;
    Ok(fit.network)
}

/// The clip level of the value targets: one obstacle radius.
pub fn target_ceiling(ball: &geometry::Ball<2>) -> f64 {
    ball.radius()
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// V_theta against the exact V on the held-out nodes (`ds_learn::ValueAccuracy`: errors against
/// the clipped exact V, the regression target; signs against the exact V itself) as JSON.
fn accuracy_json(a: &ValueAccuracy) -> Value {
    json!({
        "held_out_nodes": a.states,
        "max_abs_error_m": round9(a.max_abs_error),
        "mean_abs_error_m": round9(a.mean_abs_error),
        "sign_agreement": round9(a.sign_agreement),
        "unsafe_nodes": a.unsafe_states,
        "false_safe_nodes": a.false_safe,
        "false_safe_rate": round9(a.false_safe_rate()),
        "false_safe_rate_among_unsafe": round9(a.false_safe_rate_among_unsafe()),
        "false_unsafe_nodes": a.false_unsafe,
    })
}

/// Writes `main_b.{png,svg}` and `node_filters.md`, or skips without the dataset.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let (demos, dt, file) = match demonstrations_or_skip("JShape", ctx.source, "(b)")? {
        Ok(d) => d,
        Err(skipped) => return Ok(skipped),
    };
    let node_settings = NodeSettings::default();
    let value_settings = ValueNetSettings::default();
    let (parameters, network) = if ctx.retrain {
        eprintln!("      retraining the Neural ODE and the value network");
        let fit = fit_stable_node(&demos, Vector2::zeros(), &node_settings, &mut |_| {})?;
        let network = train_value(&fit.ds, &demos, &value_settings, true)?;
        for (name, text) in [
            ("main_b_node.json", serde_json::to_string(&fit.parameters)?),
            (
                "main_b_value.json",
                serde_json::to_string(network.parameters())?,
            ),
        ] {
            ctx.write(name, text + "\n")?;
        }
        (fit.parameters, network)
    } else {
        let parameters: StableNodeParameters = read_json(&node_fixture())?;
        let value: ValueNetworkParameters = read_json(&value_fixture())?;
        (parameters, ValueNetwork::new(value)?)
    };
    let ds = StableNode::<2>::new(parameters)?;
    let reproduction = evaluate(&ds, &demos, dt, 1e-3)?;
    let ball = obstacle()?;
    let exact = RolloutValue::new(&ds, ball, exact_settings())?;
    let learned = LearnedValue::new(network);
    let grid = demonstration_grid(&demos);
    let (_, held_out) = value_grids(&grid);
    let exact_held = exact_on(&exact, &held_out)?;
    let learned_held: Vec<f64> = nodes(&held_out)
        .iter()
        .map(|x| learned.evaluate(x).map(|v| v.value))
        .collect::<Result<_, _>>()?;
    let accuracy = ValueAccuracy::of(&learned_held, &exact_held, target_ceiling(&ball))?;
    let learned_map: Vec<f64> = nodes(&grid)
        .iter()
        .map(|x| learned.evaluate(x).map(|v| v.value))
        .collect::<Result<_, _>>()?;
    let (mut background, zero) = raster(&grid, learned_map);
    background.scale = target_ceiling(&ball);

    // Initial conditions: the demonstration starts whose exact V(x0) < 0, the first three; and the
    // first start with V(x0) >= 0, or else the held-out node nearest the first start with V >= 0.
    let mut unsafe_starts = Vec::new();
    let mut safe_start = None;
    for d in &demos {
        let x0 = d.positions[0];
        if exact.evaluate(&x0)?.value < 0.0 {
            if unsafe_starts.len() < 3 {
                unsafe_starts.push(x0);
            }
        } else if safe_start.is_none() {
            safe_start = Some(x0);
        }
    }
    let first = demos[0].positions[0];
    let safe_start = match safe_start {
        Some(x) => x,
        None => nodes(&held_out)
            .into_iter()
            .zip(&exact_held)
            .filter(|(_, v)| **v >= 0.0)
            .map(|(x, _)| x)
            .min_by(|a, b| (a - first).norm().total_cmp(&(b - first).norm()))
            .context("no held-out node is safe")?,
    };
    let mut starts = unsafe_starts.clone();
    starts.push(safe_start);

    let run = demonstration_run(dt, demos[0].positions.len());
    let stacked = StackedFilter::new(&ds, &learned, ball, gains())?;
    let mut lines = Vec::new();
    let mut markers = vec![attractor_marker(*ds.attractor())];
    let mut per_start = Vec::new();
    for (k, &x0) in starts.iter().enumerate() {
        let (mut numbers, _) = compare_rollouts(
            &ds,
            &stacked,
            &exact,
            ball,
            x0,
            &run,
            PALETTE[k % PALETTE.len()],
            10,
            &mut lines,
            &mut markers,
        )?;
        numbers.insert(
            "learned_value_at_start".into(),
            json!(round9(learned.evaluate(&x0)?.value)),
        );
        per_start.push(numbers);
    }
    let figure = Figure {
        size: (660, 940),
        caption: "(b) Neural ODE on JShape, learned V: nominal (dashed), filtered (solid)".into(),
        panels: vec![Panel::Map(MapPanel {
            axes: crate::plot::STATE_AXES,
            title: format!(
                "learned V_theta, {{V_theta = 0}} in black (alpha_L = {} 1/s)",
                ds.certificate().decay_rate()
            ),
            x: (grid.x_min, grid.x_max),
            y: (grid.y_min, grid.y_max),
            background: Some(background),
            contour: zero,
            obstacles: vec![circle((ball.centre().x, ball.centre().y), ball.radius())],
            lines,
            markers,
        })],
        arrangement: Arrangement::Row,
    };
    ctx.save(&figure, "main_b")?;

    // The filters on the same NODE from the same starts.
    let last_layer = LastLayerFilter::new(
        &ds,
        &learned,
        ball,
        LastLayerSettings::default()
            .with_value_gain(gains().value_gain)
            .with_infeasible(InfeasiblePolicy::Priority),
    )?;
    let slack = LyapunovSlackFilter::new(
        &ds,
        &learned,
        ball,
        LyapunovSlackSettings::default()
            .with_value_gain(gains().value_gain)
            .with_lyapunov_gain(ds.certificate().decay_rate())
            .with_slack_weight(SLACK_WEIGHT)
            .with_infeasible(InfeasiblePolicy::Priority),
    )?;
    let nominal_filter = safety_qp::Nominal::new(&ds, ball);
    let methods: [(&str, &dyn SafetyFilter<2>); 4] = [
        ("nominal NODE (no filter)", &nominal_filter),
        (
            "last-layer projection (Eqs. node-clf, node-cbf)",
            &last_layer,
        ),
        ("additive: CBF-on-V + CBF-on-h (stacked)", &stacked),
        (
            "additive: CBF-on-V + Lyapunov slack (Eq. qp-safety1)",
            &slack,
        ),
    ];
    let mut table = String::from(
        "# Neural ODE: filters and the learned value network\n\n\
         ## Last-layer projection against the additive filters\n\n\
         Generated by `cargo xtask reproduce-paper --only main-b`. The stable Neural ODE on LASA JShape, \
         the learned value network V_theta as V in every filter, the obstacle of panel (b); runs from \
         the four starts of panel (b) (RK4, 0.02 s, filter at every stage). Worst or mean over the \
         starts as labelled. CLF residual: max of grad V_L . x_dot + alpha_L V_L along the run \
         (<= 0: the certified decay held).\n\n\
         | method | min h (mm) | goals reached | mean intervention rate | mean effort (mm) | max CLF residual | infeasible ticks |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut method_results = Vec::new();
    let nominal_runs = starts
        .iter()
        .map(|&x0| simulate(&ds, &nominal_filter, x0, &run))
        .collect::<Result<Vec<_>, _>>()?;
    for (name, filter) in methods {
        let (mut min_h, mut reached, mut rate, mut effort) = (f64::INFINITY, 0, 0.0, 0.0);
        let (mut clf, mut infeasible) = (f64::NEG_INFINITY, 0.0f64);
        for (&x0, nominal) in starts.iter().zip(&nominal_runs) {
            let trace = simulate(&ds, filter, x0, &run)?;
            let m = Metrics::of(&trace, nominal, &metrics());
            min_h = min_h.min(m.min_safety);
            reached += usize::from(m.goal_time.is_some());
            rate += m.intervention_rate / starts.len() as f64;
            effort += m.total_effort / starts.len() as f64;
            clf = clf.max(lyapunov_residual(&trace, ds.certificate()));
            infeasible = infeasible.max(trace.infeasible_fraction());
        }
        table.push_str(&format!(
            "| {name} | {:.3} | {reached}/{} | {:.3} | {:.3} | {:.2e} | {:.1}% |\n",
            min_h * 1e3,
            starts.len(),
            rate,
            effort * 1e3,
            clf,
            100.0 * infeasible
        ));
        method_results.push(json!({
            "method": name,
            "min_h": round9(min_h),
            "goals_reached": reached,
            "mean_intervention_rate": round9(rate),
            "mean_total_effort": round9(effort),
            "max_clf_residual": round9(clf),
            "max_infeasible_fraction": round9(infeasible),
        }));
    }
    let a = accuracy_json(&accuracy);
    table.push_str(&format!(
        "\n## The learned value network against the exact rollout V\n\n\
         {} held-out nodes (41 x 41, between the 40 x 40 training nodes); errors against the exact V \
         clipped at one obstacle radius (the regression target), signs against the exact V.\n\n\
         | max abs error (mm) | mean abs error (mm) | sign agreement | false-safe (V_theta >= 0, V < 0) | false-unsafe |\n\
         |---|---|---|---|---|\n\
         | {:.3} | {:.4} | {:.2}% | {} nodes: {:.2}% of all, {:.1}% of the {} unsafe | {} nodes |\n",
        a["held_out_nodes"],
        a["max_abs_error_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
        a["mean_abs_error_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
        a["sign_agreement"].as_f64().unwrap_or(f64::NAN) * 100.0,
        a["false_safe_nodes"],
        a["false_safe_rate"].as_f64().unwrap_or(f64::NAN) * 100.0,
        a["false_safe_rate_among_unsafe"].as_f64().unwrap_or(f64::NAN) * 100.0,
        a["unsafe_nodes"],
        a["false_unsafe_nodes"],
    ));
    ctx.write("node_filters.md", &table)?;

    let results = json!({
        "parameters": {
            "dataset": "LASA JShape (mm converted to m)",
            "file": Path::new(&file).file_name().map(|f| f.to_string_lossy().to_string()),
            "weights": if ctx.retrain { "retrained (--retrain)" } else { "fixtures/models/node_jshape.json, fixtures/models/value_jshape.json" },
            "node": {
                "hidden": node_settings.hidden,
                "decay_rate_alpha_l": node_settings.decay_rate,
                "epsilon": node_settings.epsilon,
                "smoothing": node_settings.smoothing,
                "iterations": node_settings.iterations,
                "learning_rate": node_settings.learning_rate,
                "stride": node_settings.stride,
                "seed": node_settings.seed,
            },
            "value_network": {
                "hidden": value_settings.hidden,
                "iterations": value_settings.iterations,
                "learning_rate": value_settings.learning_rate,
                "seed": value_settings.seed,
                "training_grid": "40 x 40 nodes over the map",
                "targets": "exact rollout V clipped at one obstacle radius",
                "target_ceiling_m": target_ceiling(&ball),
                "held_out_grid": "41 x 41 nodes inset by a third of a training cell",
            },
            "exact_value": "rollout V through the NODE (DOPRI5 rtol 1e-6, atol 1e-9 m, variational equation), Lyapunov-level horizon with l = min V_L on the 1 mm sphere, h_eta cap",
            "terminal_level_l": round9(exact_horizon_level(&ds)?),
            "obstacle": ball_json(&ball),
            "filter": "stacked CBF-on-V + CBF-on-h with V = V_theta",
            "value_gain_alpha_v": gains().value_gain,
            "safety_gain_alpha_h": gains().safety_gain,
            "run": run_json(&run),
            "grid": grid_json(&grid),
        },
        "reproduction": {
            "velocity_error_m_per_s": round9(reproduction.velocity_error),
            "rmse_m": round9(reproduction.rmse),
            "dtw_m": round9(reproduction.dtw),
            "converged": reproduction.converged,
            "worst_final_distance_m": round9(reproduction.worst_final_distance),
        },
        "value_network_accuracy": a,
        "starts": per_start,
        "filters": method_results,
        "h_at_starts": starts.iter().map(|x| round9(ball.value(x))).collect::<Vec<_>>(),
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}

fn exact_horizon_level(ds: &StableNode<2>) -> Result<f64> {
    Ok(exact_settings()
        .horizon
        .bind(ds.certificate())?
        .terminal_level())
}
