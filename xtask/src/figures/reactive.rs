//! Fig. "reactive" (paper, Sec. "Reactive avoidance under a moving obstacle"): on two CLFD skills
//! on the simulated FR3, a sphere moved into the end-effector path along a scripted straight
//! line; the reachability filter re-evaluates V and grad V at every tick with the sphere's current
//! centre (quasi-static: `ClosedFormValue::set_safety`, no rebuild). Top and side views of the
//! nominal and filtered TCP paths, the latter coloured by the task-space correction ||u||, and
//! the sphere as a time-graded trail, filled at the closest approach. Needs CLFD.

use super::scenario::round9;
use super::skills::{
    arm_at_start, nominal_run, point_along, reach_filter, run, side_normal, skill_or_skip, Script,
    ScriptedSphere, Skill, BUFFERED_RADIUS, OBSTACLE_RADIUS, SAFETY_BUFFER,
};
use super::Produced;
use crate::plot::{circle, Arrangement, Figure, Line, MapPanel, Marker, MarkerKind, Panel};
use anyhow::{bail, Result};
use closed_loop::ArmTrace;
use nalgebra::Vector3;
use plotters::style::RGBColor;
use serde_json::{json, Value};

/// The skills of the figure, with panel titles (the paper's two).
pub const SKILLS: [(&str, &str); 2] = [
    ("bottle2shelf", "(a) Bottle-to-shelf"),
    ("platestandingtolying", "(b) Plate standing-to-lying"),
];

/// The sphere's destination: the nominal TCP path at this fraction of its arc length.
pub const PATH_FRACTION: f64 = 0.6;
/// It starts this far (m) to the side of that point (horizontal, normal to the path) ...
pub const START_OFFSET: f64 = 0.35;
/// ... and moves in a straight line at constant speed for this long (s) ...
pub const MOVE_DURATION: f64 = 2.0;
/// ... arriving this long (s) before the nominal TCP passes the point; then it stays.
pub const ARRIVAL_LEAD: f64 = 1.5;
/// The sphere starts moving at 1 s at the earliest.
pub const EARLIEST_START: f64 = 1.0;

/// One skill's runs.
struct Skillrun {
    script: Script,
    goal: Vector3<f64>,
    nominal: ArmTrace,
    filtered: ArmTrace,
}

impl Skillrun {
    fn centre(&self, time: f64) -> Vector3<f64> {
        self.script.centre(time, &self.goal)
    }
}

fn skill_run(skill: &Skill, progress: bool) -> Result<Skillrun> {
    let setup = arm_at_start(skill)?;
    let far = skill.goal.translation.vector + Vector3::new(0.0, 0.0, 10.0);
    let nominal = nominal_run(skill, &setup, far)?;
    let (to, tangent) = point_along(&nominal, PATH_FRACTION)?;
    let passing = nominal
        .samples
        .iter()
        .find(|s| s.position == to)
        .map_or(0.0, |s| s.time);
    let t1 = (passing - ARRIVAL_LEAD).max(EARLIEST_START + MOVE_DURATION);
    let script = Script {
        appear: 0.0,
        from: to + START_OFFSET * side_normal(&tangent),
        to,
        t0: t1 - MOVE_DURATION,
        t1,
    };
    if progress {
        eprintln!(
            "      {}: sphere moves in over {:.1}-{:.1} s",
            skill.id, script.t0, script.t1
        );
    }
    let mut filter = reach_filter(skill, script.from)?;
    let mut scene = ScriptedSphere::new(skill, script);
    let filtered = run(skill, &mut filter, &mut scene, &setup)?;
    Ok(Skillrun {
        script,
        goal: skill.goal.translation.vector,
        nominal,
        filtered,
    })
}

/// A sequential colour for ||u|| in [0, scale]: blue at 0 to vermillion at the scale.
fn correction_colour(u: f64, scale: f64) -> RGBColor {
    let t = if scale > 0.0 {
        (u / scale).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(mix(0.0, 213.0), mix(114.0, 94.0), mix(178.0, 0.0))
}

/// The filtered path as polylines of equal colour bins (8 levels of ||u||).
fn coloured_path(
    trace: &ArmTrace,
    axes: (usize, usize),
    scale: f64,
    label: Option<String>,
) -> Vec<Line> {
    const LEVELS: f64 = 8.0;
    let level = |u: f64| {
        if scale > 0.0 {
            ((u / scale) * (LEVELS - 1.0)).round()
        } else {
            0.0
        }
    };
    let mut lines: Vec<Line> = Vec::new();
    let mut current = f64::NAN;
    for s in &trace.samples {
        let u = s.linear_correction().norm();
        let l = level(u);
        let point = (s.position[axes.0], s.position[axes.1]);
        if l != current {
            if let Some(last) = lines.last_mut() {
                last.points.push(point);
            }
            lines.push(Line {
                points: vec![point],
                colour: correction_colour(l / (LEVELS - 1.0) * scale, scale),
                width: 3,
                dashed: false,
                label: None,
            });
            current = l;
        } else if let Some(last) = lines.last_mut() {
            last.points.push(point);
        }
    }
    if let Some(first) = lines.first_mut() {
        first.label = label;
    }
    lines
}

fn panel(title: String, axes: (usize, usize), r: &Skillrun, u_scale: f64) -> MapPanel {
    let names = ["x (m)", "y (m)", "z (m)"];
    let project = |p: &Vector3<f64>| (p[axes.0], p[axes.1]);
    let mut points: Vec<(f64, f64)> = r
        .nominal
        .samples
        .iter()
        .chain(&r.filtered.samples)
        .map(|s| project(&s.position))
        .collect();
    for c in [r.script.from, r.script.to] {
        let (x, y) = project(&c);
        points.push((x - BUFFERED_RADIUS, y - BUFFERED_RADIUS));
        points.push((x + BUFFERED_RADIUS, y + BUFFERED_RADIUS));
    }
    let lo = points.iter().fold((f64::INFINITY, f64::INFINITY), |a, p| {
        (a.0.min(p.0), a.1.min(p.1))
    });
    let hi = points
        .iter()
        .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.max(p.0), a.1.max(p.1))
        });
    let pad = 0.08 * (hi.0 - lo.0).max(hi.1 - lo.1);
    let closest = r.filtered.lowest_safety.map_or(0.0, |l| l.1);
    // The trail: the buffered sphere every 0.5 s of its motion, lighter when earlier.
    let mut lines = Vec::new();
    let steps = (MOVE_DURATION / 0.5).round() as usize;
    for k in 0..=steps {
        let t = r.script.t0 + k as f64 * (r.script.t1 - r.script.t0) / steps as f64;
        let shade = 0.25 + 0.75 * k as f64 / steps as f64;
        let mix = |a: f64, b: f64| (a + (b - a) * shade).round() as u8;
        lines.push(Line {
            points: circle(project(&r.centre(t)), BUFFERED_RADIUS),
            colour: RGBColor(mix(255.0, 178.0), mix(200.0, 24.0), mix(200.0, 43.0)),
            width: 1,
            dashed: false,
            label: (k == steps).then(|| "sphere r_buf, every 0.5 s".to_string()),
        });
    }
    lines.push(Line {
        points: r
            .nominal
            .samples
            .iter()
            .map(|s| project(&s.position))
            .collect(),
        colour: RGBColor(120, 120, 120),
        width: 2,
        dashed: true,
        label: Some("nominal".into()),
    });
    lines.extend(coloured_path(
        &r.filtered,
        axes,
        u_scale,
        Some(format!(
            "filtered, ||u|| 0 (blue) to {u_scale:.2} m/s (red)"
        )),
    ));
    let start = r
        .filtered
        .samples
        .first()
        .map_or((0.0, 0.0), |s| project(&s.position));
    let goal = r
        .filtered
        .samples
        .last()
        .map_or((0.0, 0.0), |s| project(&s.position));
    MapPanel {
        title,
        axes: [names[axes.0], names[axes.1]],
        x: (lo.0 - pad, hi.0 + pad),
        y: (lo.1 - pad, hi.1 + pad),
        background: None,
        contour: Vec::new(),
        obstacles: vec![circle(project(&r.centre(closest)), OBSTACLE_RADIUS)],
        lines,
        markers: vec![
            Marker {
                at: start,
                kind: MarkerKind::Dot,
                colour: RGBColor(0, 0, 0),
                size: 5,
            },
            Marker {
                at: goal,
                kind: MarkerKind::Goal,
                colour: RGBColor(0, 0, 0),
                size: 6,
            },
        ],
    }
}

/// The nominal run's lowest clearance from the moving sphere's buffer at its control ticks, m
/// (negative: the unfiltered skill would have entered it).
fn nominal_clearance(r: &Skillrun) -> f64 {
    r.nominal
        .samples
        .iter()
        .map(|s| (s.position - r.centre(s.time)).norm() - BUFFERED_RADIUS)
        .fold(f64::INFINITY, f64::min)
}

fn run_json(r: &Skillrun) -> Value {
    let lowest = r.filtered.lowest_safety;
    let corrected = r
        .filtered
        .samples
        .iter()
        .filter(|s| s.linear_correction().norm() > 1e-6)
        .count();
    let peak = r
        .filtered
        .samples
        .iter()
        .map(|s| s.linear_correction().norm())
        .fold(0.0, f64::max);
    json!({
        "sphere_from_m": r.script.from.iter().map(|v| round9(*v)).collect::<Vec<_>>(),
        "sphere_to_m": r.script.to.iter().map(|v| round9(*v)).collect::<Vec<_>>(),
        "move_s": [round9(r.script.t0), round9(r.script.t1)],
        "nominal_min_clearance_buffer_cm": round9(100.0 * nominal_clearance(r)),
        "min_clearance_buffer_cm": lowest.map(|l| round9(100.0 * l.0)),
        "min_clearance_obstacle_cm": lowest.map(|l| round9(100.0 * (l.0 + SAFETY_BUFFER))),
        "closest_approach_s": lowest.map(|l| round9(l.1)),
        "corrected_tick_fraction": round9(corrected as f64 / r.filtered.samples.len().max(1) as f64),
        "peak_correction_m_per_s": round9(peak),
        "outcome": super::table2::outcome(&r.filtered),
        "limit_violations": r.filtered.limit_violations,
    })
}

/// Regenerates `reactive.png` and `reactive.svg`.
pub fn make(ctx: &mut super::Context<'_>) -> Result<Produced> {
    let mut skills = Vec::new();
    for (id, _) in SKILLS {
        match skill_or_skip(id, ctx.source, "Fig. reactive")? {
            Ok(skill) => skills.push(skill),
            Err(skipped) => return Ok(skipped),
        }
    }
    let mut runs = Vec::new();
    for skill in &skills {
        runs.push(skill_run(skill, ctx.progress)?);
    }
    // The nominal path must meet the sphere's final position (else nothing is avoided), and
    // the filtered path must never enter the physical sphere.
    for (r, (id, _)) in runs.iter().zip(SKILLS) {
        if r.filtered
            .lowest_safety
            .is_none_or(|l| l.0 + SAFETY_BUFFER < 0.0)
        {
            bail!("{id}: the filtered TCP entered the moving sphere");
        }
        if nominal_clearance(r) >= 0.0 {
            bail!("{id}: the scripted sphere does not meet the nominal TCP path");
        }
        if let closed_loop::ArmOutcome::Failed { time, error } = &r.filtered.outcome {
            bail!("{id}: the filtered run failed at {time:.2} s: {error}");
        }
    }
    let u_scale = runs
        .iter()
        .flat_map(|r| &r.filtered.samples)
        .map(|s| s.linear_correction().norm())
        .fold(0.0, f64::max);
    let mut panels = Vec::new();
    for (r, (_, title)) in runs.iter().zip(SKILLS) {
        panels.push(Panel::Map(panel(
            format!("{title}: top view"),
            (0, 1),
            r,
            u_scale,
        )));
        panels.push(Panel::Map(panel(
            format!("{title}: side view"),
            (0, 2),
            r,
            u_scale,
        )));
    }
    let figure = Figure {
        size: (1400, 1200),
        caption: "Fig. reactive: a sphere moved into the TCP path, V re-evaluated every tick (simulated FR3)".into(),
        panels,
        arrangement: Arrangement::Grid { columns: 2 },
    };
    ctx.save(&figure, "reactive")?;
    let results = json!({
        "obstacle_radius_m": OBSTACLE_RADIUS,
        "safety_buffer_m": SAFETY_BUFFER,
        "path_fraction": PATH_FRACTION,
        "start_offset_m": START_OFFSET,
        "move_duration_s": MOVE_DURATION,
        "arrival_lead_s": ARRIVAL_LEAD,
        "earliest_start_s": EARLIEST_START,
        "skills": runs.iter().zip(SKILLS).map(|(r, (id, _))| (id.to_string(), run_json(r)))
            .collect::<serde_json::Map<_, _>>(),
    });
    Ok(Produced {
        results,
        skipped: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use serde_json::Value;

    /// On the committed Fig. "reactive" (`results.json`, kept current by
    /// `committed_outputs_are_up_to_date`): the scripted sphere crosses each nominal path, and the
    /// filtered TCP never enters the physical sphere and reaches the goal.
    #[test]
    fn committed_reactive_runs_avoid_the_moving_sphere() {
        let path = crate::workspace_root().join("docs/paper/results.json");
        let all: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let skills = &all["outputs"]["reactive"]["results"]["skills"];
        for (id, _) in super::SKILLS {
            let run = &skills[id];
            assert!(
                run["nominal_min_clearance_buffer_cm"].as_f64().unwrap() < 0.0,
                "{id}"
            );
            assert!(
                run["min_clearance_obstacle_cm"].as_f64().unwrap() > 0.0,
                "{id}"
            );
            assert!(
                run["outcome"].as_str().unwrap().starts_with("reached"),
                "{id}"
            );
            assert_eq!(run["limit_violations"], 0, "{id}");
        }
    }
}
