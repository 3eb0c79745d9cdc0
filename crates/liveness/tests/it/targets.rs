//! The small version of the benchmark: a few hundred runs over every family, and the issue's
//! targets asserted on them for the filters that claim safety.

use crate::common::models;
use liveness::{Benchmark, Case, Family, FamilyReport, Method, Tally, DEFAULT_METHOD};

/// The scenes of the test (the xtask's default seed is another).
const SEED: u64 = 2024;

/// The filters run: the default and the baselines that claim safety (CBF-on-V alone is not
/// claimed safe from V < 0; the xtask reports it).
const METHODS: [Method; 3] = [DEFAULT_METHOD, Method::CbfOnH, Method::Modulation];

fn describe_case(family: Family, c: &Case) -> String {
    format!(
        "seed {SEED}, family {family}, scene {}, start {}, x0 = ({:.6}, {:.6}), V(x0) = {:.4}: {:?}, lowest h {:?}, {} of {} ticks intervened",
        c.scene, c.start, c.x0.x, c.x0.y, c.value, c.run.end, c.run.lowest_safety, c.run.intervening_ticks, c.run.ticks
    )
}

fn describe(family: Family, t: &Tally) -> String {
    let mut s = format!(
        "{family} / {}: all {:?}\n  V(x0) >= 0 {:?}\n  V(x0) < 0 {:?}\n  intervention {:?} (rate {:.5})\n  lowest h {:.3e}",
        t.method.key(),
        t.all,
        t.safe_start,
        t.unsafe_start,
        t.intervention,
        t.intervention.rate(),
        t.lowest_safety
    );
    for c in t.cases.iter().chain(&t.intervening_cases) {
        s.push_str(&format!("\n  case: {}", describe_case(family, c)));
    }
    s
}

fn run(family: Family, runs: usize) -> (Benchmark<'static>, FamilyReport) {
    let bench = Benchmark::new(family, runs, SEED, models()).unwrap();
    let report = bench.run(&METHODS).unwrap();
    for t in &report.tallies {
        println!("{}", describe(family, t));
    }
    (bench, report)
}

/// The targets on one family's runs (failures name the scenes to reproduce them):
/// - no run of the default filter meets h < 0 at any RK4 stage (sampled loop: plant step);
/// - nor does a run of a baseline that claims safety where its guarantee applies: static
///   obstacles that are apart (a smooth h for CBF-on-h, separate obstacles for modulation's
///   product), in the continuous-time loop (RK4 with the filter at every stage); the baselines'
///   collisions elsewhere (touching obstacles, moving ones, held commands) are reported by the
///   xtask, not claimed;
/// - the default filter brings every start with V(x0) >= 0 to the goal, and, where the obstacles
///   are static and the loop is RK4 with the filter at every stage, never corrects a run whose
///   nominal future is safe (the paper's property is the continuous-time one; a held command
///   leaves the nominal flow between ticks);
/// - the default filter brings at least 99% of the starts with V(x0) < 0 to the goal, in every
///   scene (touching obstacles included: the escape follows the boundary out of a concave corner,
///   docs/math.md "Escape from V < 0").
fn assert_targets(bench: &Benchmark<'_>, report: &FamilyReport, continuous_static: bool) {
    let family = report.family;
    let mut failures = Vec::new();
    for t in &report.tallies {
        if t.method == DEFAULT_METHOD && t.all.collided > 0 {
            failures.push(format!(
                "{} collided {} times",
                t.method.key(),
                t.all.collided
            ));
        } else if t.method.claims_safety() && continuous_static && t.apart.collided > 0 {
            failures.push(format!(
                "{} collided {} times in scenes whose obstacles are apart",
                t.method.key(),
                t.apart.collided
            ));
        }
    }
    let d = report.tally(DEFAULT_METHOD).unwrap();
    assert_eq!(d.all.runs, report.starts);
    if d.safe_start.reached != d.safe_start.runs {
        failures.push(format!(
            "default: {} of {} starts with V(x0) >= 0 reached the goal",
            d.safe_start.reached, d.safe_start.runs
        ));
    }
    // Zero intervention where the nominal future is safe holds wherever the value functions
    // certify V. Near a star's centre (the one non-convex shape) a search can still end
    // unresolved, and then V is a lower bound (`MinimiserKind::Bound`) on which the filter
    // conservatively acts (docs/math.md, "Minimum search"): such runs are allowed in scenes with
    // a star, and every one of them is named; anywhere else an intervention fails the test.
    if continuous_static && d.intervention.intervening_ticks > 0 {
        let all_named = d.intervention.runs_with_intervention <= d.intervening_cases.len();
        let star_scene = |c: &Case| {
            bench
                .scene(c.scene)
                .unwrap()
                .obstacles
                .iter()
                .any(|o| o.kind() == "star")
        };
        if !all_named || !d.intervening_cases.iter().all(star_scene) {
            failures.push(format!(
                "default: intervened on {} of {} ticks of {} runs with a safe nominal future",
                d.intervention.intervening_ticks,
                d.intervention.ticks,
                d.intervention.runs_with_intervention
            ));
        }
    }
    let unsafe_start = &d.unsafe_start;
    if 100 * unsafe_start.reached < 99 * unsafe_start.runs {
        failures.push(format!(
            "default: {} of {} starts with V(x0) < 0 reached the goal (target 99%; in scenes \
             whose obstacles are apart: {} of {})",
            unsafe_start.reached,
            unsafe_start.runs,
            d.apart_unsafe_start.reached,
            d.apart_unsafe_start.runs
        ));
    }
    let details: Vec<String> = report.tallies.iter().map(|t| describe(family, t)).collect();
    assert!(
        failures.is_empty(),
        "{family}: {}\n{}",
        failures.join("; "),
        details.join("\n")
    );
}

#[test]
fn spiral_scenes_meet_the_targets() {
    let (b, r) = run(Family::Spiral, 60);
    assert_targets(&b, &r, true);
}

#[test]
fn non_normal_linear_scenes_meet_the_targets() {
    let (b, r) = run(Family::Linear, 20);
    assert_targets(&b, &r, true);
}

#[test]
fn lpvds_scenes_meet_the_targets() {
    let (b, r) = run(Family::Lpvds, 10);
    assert_targets(&b, &r, true);
}

#[test]
fn neural_ode_scenes_meet_the_targets() {
    let (b, r) = run(Family::Node, 2);
    assert_targets(&b, &r, true);
}

#[test]
fn moving_obstacle_scenes_meet_the_targets() {
    let (b, r) = run(Family::Moving, 30);
    assert_targets(&b, &r, false);
}

#[test]
fn sampled_data_scenes_meet_the_targets() {
    let (b, r) = run(Family::Sampled, 30);
    assert_targets(&b, &r, false);
}
