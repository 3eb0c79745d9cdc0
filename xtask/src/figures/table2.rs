//! Table II (paper, Sec. "Anticipatory versus reactive intervention"): on each of three CLFD
//! skills, the reachability filter (the default `BarrierFilter` on the exact V of the learned
//! LieFlow DS) against the distance CBF h = ||p_ee - c|| - r_buf on the same policy, on the
//! simulated FR3 (filter at 100 Hz, the `arm` crate's 1 kHz shaper and plant), with a static
//! sphere on each nominal path. Needs CLFD (the demonstration starts); skipped without it.

use super::scenario::round9;
use super::skills::{
    arm_at_start, chart_ball, distance_filter, nominal_run, point_along, reach_filter, run,
    side_normal, skill_or_skip, Script, ScriptedSphere, Skill, BUFFERED_RADIUS, DISTANCE_GAIN,
    HIDDEN_HEIGHT, OBSTACLE_RADIUS, SAFETY_BUFFER,
};
use super::Produced;
use anyhow::{bail, Result};
use closed_loop::{ArmOutcome, ArmTrace, MetricSettings, Metrics};
use nalgebra::Vector3;
use reach_value::{MinimiserKind, ValueFunction};
use safety_qp::Nominal;
use serde_json::{json, Value};
use std::fmt::Write as _;

/// The skills of the table, with the paper's column titles, in the paper's order.
pub const SKILLS: [(&str, &str); 3] = [
    ("bottle2shelf", "Bottle-to-shelf"),
    ("pouring", "Pouring"),
    ("platestandingtolying", "Plate std.-to-lying"),
];

/// The paper's hardware numbers per skill (ours, CBF-h): lead (s), active fraction, boundary
/// distance (cm), jerk RMS (m/s^3).
const PAPER: [[(f64, f64); 4]; 3] = [
    [(2.12, 0.11), (0.067, 0.095), (13.6, 34.8), (163.0, 460.0)],
    [(1.11, 0.12), (0.239, 0.322), (34.4, 42.4), (281.0, 1104.0)],
    [(0.86, 0.12), (0.205, 0.139), (20.9, 33.3), (85.0, 92.0)],
];

/// The sphere appears at this time, s (before, it is out of the scene): every filter learns of
/// it at the same tick, so the intervention lead compares how early each reacts to it (a sphere
/// present from t = 0 on the nominal path would make V(x0) < 0, and the lead only the time of
/// closest approach).
pub const APPEAR: f64 = 1.0;

/// Where the sphere sits: at this fraction of the nominal TCP path's arc length ...
pub const PATH_FRACTION: f64 = 0.4;
/// ... moved this far (m) off the path, sideways (horizontal, normal to the path), so that the
/// nominal path still crosses the buffered sphere but not through its centre (a head-on
/// approach, where a distance CBF stalls, is the subject of Fig. "saddle").
pub const SIDE_OFFSET: f64 = 0.02;
/// The boundary distance counts the TCP's arc length while within this distance of the buffered
/// sphere's surface, m.
pub const BOUNDARY_BAND: f64 = 0.03;

/// One filter's row of the table.
struct Row {
    metrics: Metrics,
    trace: ArmTrace,
    /// For the reachability filter: ticks whose V was a certified bound rather than a located
    /// minimum (`MinimiserKind::Bound`, on the unsafe side), re-evaluated at the recorded states.
    bound_ticks: Option<usize>,
}

impl Row {
    fn json(&self) -> Value {
        let m = &self.metrics;
        let lowest = self.trace.lowest_safety.map(|(h, t, _)| (h, t));
        json!({
            "intervention_lead_s": m.intervention_lead.map(round9),
            "active_fraction": round9(m.active_fraction),
            "boundary_distance_cm": round9(100.0 * m.boundary_distance),
            "jerk_rms_m_per_s3": round9(m.jerk_rms),
            "min_clearance_buffer_cm": lowest.map(|(h, _)| round9(100.0 * h)),
            "min_clearance_obstacle_cm": lowest.map(|(h, _)| round9(100.0 * (h + SAFETY_BUFFER))),
            "closest_approach_time_s": lowest.map(|(_, t)| round9(t)),
            "first_correction_s": first_correction(&self.trace).map(round9),
            "path_deviation_m_s": round9(m.path_deviation),
            "corrected_ticks": self.trace.samples.iter()
                .filter(|s| s.status != safety_qp::FilterStatus::Passthrough).count(),
            "collided": collided(&self.trace),
            "goal_time_s": match self.trace.outcome {
                ArmOutcome::Reached { time } => Some(round9(time)),
                _ => None,
            },
            "outcome": outcome(&self.trace),
            "limit_violations": self.trace.limit_violations,
            "infeasible_ticks": self.trace.infeasible_ticks,
            "value_when_the_sphere_appears": self
                .trace
                .samples
                .iter()
                .find(|s| s.time >= APPEAR)
                .and_then(|s| s.value)
                .map(round9),
            "ticks": self.trace.samples.len(),
            "bound_ticks": self.bound_ticks,
        })
    }
}

/// The first tick whose TCP velocity correction exceeds the metrics' threshold, s.
fn first_correction(trace: &ArmTrace) -> Option<f64> {
    let eps = MetricSettings::default().intervention_threshold;
    trace
        .samples
        .iter()
        .find(|s| s.linear_correction().norm() > eps)
        .map(|s| s.time)
}

/// A collision: the TCP inside the physical sphere at some plant step.
fn collided(trace: &ArmTrace) -> bool {
    trace
        .lowest_safety
        .is_none_or(|(h, _, _)| h + SAFETY_BUFFER < 0.0)
}

pub fn outcome(trace: &ArmTrace) -> String {
    match &trace.outcome {
        ArmOutcome::Reached { time } => format!("reached at {time:.2} s"),
        ArmOutcome::TimedOut {
            position_error,
            orientation_error,
        } => format!(
            "timed out {:.1} mm / {orientation_error:.3} rad from the goal",
            position_error * 1e3
        ),
        ArmOutcome::Failed { time, error } => format!("failed at {time:.2} s: {error}"),
    }
}

/// One skill's scene and runs.
struct Column {
    centre: Vector3<f64>,
    nominal: ArmTrace,
    ours: Row,
    cbf: Row,
}

/// The sphere's centre on the skill's nominal path ([`PATH_FRACTION`], [`SIDE_OFFSET`]).
pub fn sphere_centre(nominal: &ArmTrace) -> Result<Vector3<f64>> {
    let (on_path, tangent) = point_along(nominal, PATH_FRACTION)?;
    Ok(on_path + SIDE_OFFSET * side_normal(&tangent))
}

fn column(skill: &Skill, progress: bool) -> Result<Column> {
    let setup = arm_at_start(skill)?;
    // The nominal path first (h against a ball far away), then the sphere on it.
    let goal = skill.goal.translation.vector;
    let far = goal + Vector3::new(0.0, 0.0, HIDDEN_HEIGHT);
    let free = nominal_run(skill, &setup, far)?;
    let centre = sphere_centre(&free)?;
    let passing = free
        .samples
        .iter()
        .min_by(|a, b| {
            (a.position - centre)
                .norm()
                .total_cmp(&(b.position - centre).norm())
        })
        .map_or(0.0, |s| s.time);
    if passing < APPEAR + 1.0 {
        bail!(
            "{}: the nominal TCP passes the sphere at {passing:.2} s, less than 1 s after it \
             appears ({APPEAR} s)",
            skill.id
        );
    }
    let script = Script {
        appear: APPEAR,
        from: centre,
        to: centre,
        t0: APPEAR,
        t1: APPEAR,
    };
    let nominal = run(
        skill,
        &mut Nominal::new(&skill.ds, chart_ball(skill, far)?),
        &mut ScriptedSphere::new(skill, script),
        &setup,
    )?;
    let metric_settings = MetricSettings::default().with_boundary_band(BOUNDARY_BAND);
    let nominal_trace = nominal.position_trace(&goal);
    let row = |trace: ArmTrace| Row {
        metrics: Metrics::of(
            &trace.position_trace(&goal),
            &nominal_trace,
            &metric_settings,
        ),
        trace,
        bound_ticks: None,
    };
    if progress {
        eprintln!("      {}: reachability filter", skill.id);
    }
    let mut filter = reach_filter(skill, far)?;
    let mut ours = row(run(
        skill,
        &mut filter,
        &mut ScriptedSphere::new(skill, script),
        &setup,
    )?);
    // The value function now holds the sphere where it appeared: re-evaluate the ticks since.
    let value = &filter.values()[0];
    let mut bounds = 0;
    for s in ours.trace.samples.iter().filter(|s| s.time >= APPEAR) {
        if value.evaluate(&s.chart)?.minimiser.kind == MinimiserKind::Bound {
            bounds += 1;
        }
    }
    ours.bound_ticks = Some(bounds);
    if progress {
        eprintln!("      {}: distance CBF", skill.id);
    }
    let cbf = row(run(
        skill,
        &mut distance_filter(skill, far)?,
        &mut ScriptedSphere::new(skill, script),
        &setup,
    )?);
    Ok(Column {
        centre,
        nominal,
        ours,
        cbf,
    })
}

/// Reads one metric of a row.
type MetricOf = fn(&Metrics) -> Option<f64>;

/// A row of the table: name, digits, the metric, whether higher is better, the paper's (ours,
/// CBF-h) per skill.
type MetricRow = (&'static str, usize, MetricOf, bool, [Option<(f64, f64)>; 3]);

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("never".into(), |v| format!("{v:.digits$}"))
}

/// Regenerates `table2.md` and `table2.json`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let mut skills = Vec::new();
    for (id, _) in SKILLS {
        match skill_or_skip(id, ctx.source, "Table II")? {
            Ok(skill) => skills.push(skill),
            Err(skipped) => return Ok(skipped),
        }
    }
    let mut columns = Vec::new();
    for skill in &skills {
        columns.push(column(skill, ctx.progress)?);
    }
    for (c, (id, _)) in columns.iter().zip(SKILLS) {
        if c.nominal.lowest_safety.is_none_or(|l| l.0 >= 0.0) {
            bail!("{id}: the nominal run does not enter the buffered sphere");
        }
        for (name, row) in [("reachability filter", &c.ours), ("distance CBF", &c.cbf)] {
            if collided(&row.trace) {
                bail!("{id}: the {name} let the TCP into the sphere");
            }
            if let ArmOutcome::Failed { time, error } = &row.trace.outcome {
                bail!("{id}: the {name} run failed at {time:.2} s: {error}");
            }
        }
    }
    let mut md = String::new();
    writeln!(
        md,
        "# Table II on the simulated FR3\n\n\
         Regenerated by `cargo xtask reproduce-paper --only table2` (needs CLFD). Each skill is \
         the committed LieFlow DS (`fixtures/models/lieflow_<skill>.json`) run from its first \
         demonstration's start on the simulated FR3: filter at 100 Hz on the goal chart, the \
         chart velocity turned into the TCP twist, the `arm` crate's 1 kHz twist shaper, \
         damped least-squares resolution, joint shaper and plant (no command latency). A sphere \
         of radius {:.0} cm plus a {:.0} cm buffer (r_buf = {:.0} cm) appears at t = {APPEAR} s \
         {:.0} cm to the side of the nominal TCP path at {:.0}% of its length, so the nominal \
         run enters it; both filters learn of it at the same tick. *ours*: the default \
         `BarrierFilter` on the certified V (`ClosedFormValue` of the LieFlow DS with \
         `ChartSafety`: the located minimum, or a certified lower bound where the search does \
         not resolve it, counted below); *CBF-h*: the distance CBF h = ||p_ee - c|| - r_buf \
         (alpha_h = {:.0} 1/s, the baseline the paper describes: it engages about 1 / alpha_h s \
         before the buffer) on the same policy. Metrics from `closed_loop::Metrics` on the TCP \
         position at the filter's ticks, with the correction the commanded minus the nominal \
         TCP velocity: intervention lead (time of closest approach minus the first tick whose \
         correction exceeds 1e-6 m/s), correction-active fraction (of the run's time), boundary \
         distance (arc length within {:.0} cm of the buffered surface), RMS jerk of the \
         commanded TCP velocity (second difference of the 100 Hz filter output over 10 ms; the \
         robot's motion, shaped at 1 kHz, is smoother), path deviation from the nominal run \
         (integral of the distance, m s) and the time to the goal. The paper's numbers are from \
         the real arm with a mocap-tracked sphere, ours from the simulation: the last column \
         says, per metric, whether the paper's ordering (ours better than CBF-h) holds here.\n",
        OBSTACLE_RADIUS * 100.0,
        SAFETY_BUFFER * 100.0,
        BUFFERED_RADIUS * 100.0,
        SIDE_OFFSET * 100.0,
        PATH_FRACTION * 100.0,
        DISTANCE_GAIN,
        BOUNDARY_BAND * 100.0,
    )?;
    let titles: Vec<&str> = SKILLS.iter().map(|(_, t)| *t).collect();
    writeln!(
        md,
        "| Metric | {} | ours better on |\n|---|---|---|---|---|---|---|---|",
        titles
            .iter()
            .map(|t| format!("{t}: ours (paper) | {t}: CBF-h (paper)"))
            .collect::<Vec<_>>()
            .join(" | ")
    )?;
    // (name, digits, the metric, higher is better, the paper's numbers per skill)
    let paper = |r: usize| PAPER.map(|p| Some(p[r]));
    let metric_rows: [MetricRow; 6] = [
        (
            "Intervention lead (s) ↑",
            2,
            |m| m.intervention_lead,
            true,
            paper(0),
        ),
        (
            "Correction-active fraction ↓",
            3,
            |m| Some(m.active_fraction),
            false,
            paper(1),
        ),
        (
            "Boundary distance (cm) ↓",
            1,
            |m| Some(100.0 * m.boundary_distance),
            false,
            paper(2),
        ),
        (
            "Command jerk RMS (m/s^3) ↓",
            0,
            |m| Some(m.jerk_rms),
            false,
            paper(3),
        ),
        (
            "Path deviation (m s) ↓",
            3,
            |m| Some(m.path_deviation),
            false,
            [None; 3],
        ),
        ("Time to goal (s) ↓", 2, |m| m.goal_time, false, [None; 3]),
    ];
    for (name, digits, get, higher, paper) in &metric_rows {
        let mut better = 0;
        let cells: Vec<String> = columns
            .iter()
            .zip(paper)
            .flat_map(|(c, paper)| {
                let (ours, cbf) = (get(&c.ours.metrics), get(&c.cbf.metrics));
                if let (Some(o), Some(b)) = (ours, cbf) {
                    if (*higher && o > b) || (!*higher && o < b) {
                        better += 1;
                    }
                }
                let note = |p: Option<f64>| p.map_or(String::new(), |p| format!(" ({p})"));
                [
                    format!("{}{}", cell(ours, *digits), note(paper.map(|p| p.0))),
                    format!("{}{}", cell(cbf, *digits), note(paper.map(|p| p.1))),
                ]
            })
            .collect();
        writeln!(
            md,
            "| {name} | {} | {better} of {} skills |",
            cells.join(" | "),
            columns.len()
        )?;
    }
    writeln!(
        md,
        "\n| Skill | nominal: min clearance to r_buf (cm) | ours: first correction (s), min clearance \
         (cm), outcome | CBF-h: first correction (s), min clearance (cm), outcome | ours: ticks \
         since the sphere appeared with V a bound |\n|---|---|---|---|---|"
    )?;
    for (c, (_, title)) in columns.iter().zip(SKILLS) {
        let clearance = |t: &ArmTrace| t.lowest_safety.map_or(f64::NAN, |l| 100.0 * l.0);
        let first = |r: &Row| cell(first_correction(&r.trace), 2);
        writeln!(
            md,
            "| {title} | {:.1} | {}, {:.1}, {} | {}, {:.1}, {} | {} of {} |",
            clearance(&c.nominal),
            first(&c.ours),
            clearance(&c.ours.trace),
            outcome(&c.ours.trace),
            first(&c.cbf),
            clearance(&c.cbf.trace),
            outcome(&c.cbf.trace),
            c.ours.bound_ticks.unwrap_or(0),
            c.ours
                .trace
                .samples
                .iter()
                .filter(|s| s.time >= APPEAR)
                .count(),
        )?;
    }
    let early: Vec<&str> = columns
        .iter()
        .zip(SKILLS)
        .filter(|(c, _)| first_correction(&c.ours.trace).is_some_and(|t| t < APPEAR))
        .map(|(_, (_, title))| title)
        .collect();
    if !early.is_empty() {
        writeln!(
            md,
            "\nOn {} the reachability filter corrects before the sphere appears: with the \
             sphere out of the scene its V at the start is a certified lower bound below 0, not \
             a located minimum (on the trained weights the search's window bounds are loose, \
             docs/math.md \"LieFlow flow and window bounds\"), so its lead there counts from \
             t = 0 and overstates the anticipation; the bound is on the unsafe side, never \
             false safe.",
            early.join(", ")
        )?;
    }
    writeln!(
        md,
        "\nNo run lets the TCP into the physical sphere (checked at every 1 kHz plant step; a \
         negative clearance to r_buf is a run inside the buffer). Held at 100 Hz behind the \
         shapers' lag, a hard-binding barrier can cross its surface by millimetres \
         (docs/math.md, \"SE(3) skills on the simulated arm\")."
    )?;
    ctx.write("table2.md", md)?;
    let entries: Vec<Value> = columns
        .iter()
        .zip(SKILLS)
        .map(|(c, (id, _))| {
            json!({
                "skill": id,
                "sphere_centre_m": c.centre.iter().map(|v| round9(*v)).collect::<Vec<_>>(),
                "nominal_min_clearance_buffer_cm":
                    c.nominal.lowest_safety.map(|l| round9(100.0 * l.0)),
                "ours": c.ours.json(),
                "cbf_h": c.cbf.json(),
            })
        })
        .collect();
    let results = json!({
        "obstacle_radius_m": OBSTACLE_RADIUS,
        "safety_buffer_m": SAFETY_BUFFER,
        "appear_s": APPEAR,
        "path_fraction": PATH_FRACTION,
        "side_offset_m": SIDE_OFFSET,
        "boundary_band_m": BOUNDARY_BAND,
        "distance_cbf_gain_per_s": DISTANCE_GAIN,
        "reach_filter": "safety_qp::BarrierSettings::default() on reach_value::ClosedFormSettings::default()",
        "control_period_s": super::skills::run_settings().control_period,
        "plant_period_s": super::skills::run_settings().shaper.twist.period,
        "skills": entries,
    });
    ctx.write(
        "table2.json",
        serde_json::to_string_pretty(&results)? + "\n",
    )?;
    Ok(Produced {
        results,
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use serde_json::Value;

    /// The paper's claims on the committed Table II (kept current by
    /// `committed_outputs_are_up_to_date`): no run enters the physical sphere, while every
    /// nominal run enters the buffered one; the reachability filter intervenes earlier than the
    /// distance CBF on every skill.
    #[test]
    fn committed_table2_holds_the_papers_claims() {
        let path = crate::workspace_root().join("docs/paper/table2.json");
        let table: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let skills = table["skills"].as_array().unwrap();
        assert_eq!(skills.len(), super::SKILLS.len());
        for (entry, (id, _)) in skills.iter().zip(super::SKILLS) {
            assert_eq!(entry["skill"], id);
            assert!(entry["nominal_min_clearance_buffer_cm"].as_f64().unwrap() < 0.0);
            for filter in ["ours", "cbf_h"] {
                let row = &entry[filter];
                assert_eq!(row["collided"], false, "{id} {filter}");
                assert!(
                    row["min_clearance_obstacle_cm"].as_f64().unwrap() > 0.0,
                    "{id} {filter}"
                );
                assert_eq!(row["limit_violations"], 0, "{id} {filter}");
                assert!(
                    row["goal_time_s"].is_number(),
                    "{id} {filter} did not reach the goal"
                );
            }
            let ours = entry["ours"]["intervention_lead_s"].as_f64().unwrap();
            let cbf = entry["cbf_h"]["intervention_lead_s"].as_f64().unwrap();
            assert!(
                ours > cbf,
                "{id}: lead {ours} s against the distance CBF's {cbf} s"
            );
        }
    }
}
