//! The scene generator: deterministic for (seed, family, index), and every scene keeps the
//! documented rules (obstacle count, size and placement, Assumption 3, starts clear of the
//! obstacles, moving obstacles on the nominal path).

use crate::common::models;
use ds_models::Flow;
use geometry::{SafetyFunction, Union};
use liveness::{
    closed_form_settings, rollout_settings, Benchmark, Family, Method, MotionKind, Placement,
    Scene, SceneDs,
};
use reach_value::{ClosedFormValue, RolloutValue, ValueFunction};

fn inside(
    x: &nalgebra::Vector2<f64>,
    min: &nalgebra::Vector2<f64>,
    max: &nalgebra::Vector2<f64>,
) -> bool {
    (0..2).all(|i| min[i] <= x[i] && x[i] <= max[i])
}

fn bench(family: Family, runs: usize, seed: u64) -> Benchmark<'static> {
    Benchmark::new(family, runs, seed, models()).unwrap()
}

/// V at x for the obstacles `union`, by the scene's certified value function.
fn value(
    scene: &Scene<'_>,
    union: Union<liveness::Obstacle>,
    eta: f64,
    x: &nalgebra::Vector2<f64>,
) -> f64 {
    match &scene.ds {
        SceneDs::Spiral(d) => {
            ClosedFormValue::new(d, union, closed_form_settings(eta))
                .unwrap()
                .evaluate(x)
                .unwrap()
                .value
        }
        SceneDs::Linear(d) => {
            ClosedFormValue::new(d, union, closed_form_settings(eta))
                .unwrap()
                .evaluate(x)
                .unwrap()
                .value
        }
        SceneDs::Lpvds(d) => {
            RolloutValue::new(*d, union, rollout_settings(eta))
                .unwrap()
                .evaluate(x)
                .unwrap()
                .value
        }
        SceneDs::Node(d) => {
            RolloutValue::new(*d, union, rollout_settings(eta))
                .unwrap()
                .evaluate(x)
                .unwrap()
                .value
        }
    }
}

#[test]
fn a_scene_depends_on_the_seed_family_and_index_only() {
    for family in Family::ALL {
        let a = bench(family, 30, 7).scene(2).unwrap();
        let b = bench(family, 3000, 7).scene(2).unwrap();
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{family}");
        let c = bench(family, 30, 8).scene(2).unwrap();
        assert_ne!(a.starts, c.starts, "{family}: another seed, other starts");
        let d = bench(family, 30, 7).scene(3).unwrap();
        assert_ne!(a.starts, d.starts, "{family}: another index, other starts");
    }
    // Families draw from their own streams.
    let spiral = bench(Family::Spiral, 30, 7).scene(0).unwrap();
    let sampled = bench(Family::Sampled, 30, 7).scene(0).unwrap();
    assert_ne!(spiral.starts, sampled.starts);
}

#[test]
fn every_scene_keeps_the_generator_rules() {
    for family in Family::ALL {
        let b = bench(family, 400, 11);
        let s = *b.settings();
        let scenes = if matches!(family, Family::Lpvds | Family::Node) {
            20
        } else {
            40
        };
        let mut redraws = 0;
        for index in 0..scenes {
            let scene = b.scene(index).unwrap();
            redraws += scene.redraws + scene.start_redraws;
            let attractor = scene.ds.attractor();
            let n = scene.obstacles.len();
            assert!((1..=5).contains(&n), "{family} {index}: {n} obstacles");
            for (k, o) in scene.obstacles.iter().enumerate() {
                let moving = scene.motion.is_some_and(|m| m.obstacle == k);
                let (low, high) = if moving { s.moving_size() } else { s.size };
                let r = o.outer_radius();
                assert!(
                    r >= low * (1.0 - 1e-12) && r <= high * (1.0 + 1e-12),
                    "{family} {index}: size {r}"
                );
                // Assumption 3: the eta-ball around x* is clear, as the value function checks.
                assert!(
                    o.lower_bound_on_ball(&attractor, s.eta) > 0.0,
                    "{family} {index}"
                );
                if moving {
                    continue;
                }
                match s.placement {
                    Placement::AroundAttractor => {
                        let gap = (o.centre() - attractor).norm() - r;
                        assert!(
                            gap >= s.gap.0 - 1e-12 && gap <= s.gap.1 + 1e-12,
                            "{family} {index}: gap {gap}"
                        );
                    }
                    Placement::InStartBox => {
                        let c = o.centre();
                        assert!(inside(&c, s.domain.min(), s.domain.max()));
                        assert!(o.value(&attractor) >= s.gap.0);
                    }
                }
            }
            assert_eq!(scene.starts.len(), s.starts_per_scene);
            for x0 in &scene.starts {
                assert!(inside(x0, s.domain.min(), s.domain.max()));
                for o in &scene.obstacles {
                    assert!(
                        o.value(x0) > s.start_clearance,
                        "{family} {index}: start {x0:?} in {o:?}"
                    );
                }
            }
            if let Some(m) = &scene.motion {
                let SceneDs::Spiral(ds) = &scene.ds else {
                    panic!("{family}: moving scenes are spirals")
                };
                let x0 = scene.starts[0];
                // At rest on the nominal path, `lead` after arrival; at t = 0 at `from`.
                assert!((ds.flow(&x0, m.arrival + m.lead) - m.to).norm() < 1e-12);
                assert_eq!(scene.obstacles[m.obstacle].centre(), m.from);
                assert_eq!(m.centre_at(m.arrival), m.to);
                assert_eq!(m.centre_at(1e9), m.to);
                let r = scene.obstacles[m.obstacle].outer_radius();
                for k in 0..=100 {
                    let t = m.arrival * k as f64 / 100.0;
                    let c = m.centre_at(t);
                    if m.kind == MotionKind::Jump && t < m.arrival {
                        assert_eq!(c, m.from);
                    }
                    assert!((c - attractor).norm() >= r + s.gap.0 - 1e-9);
                    assert!((ds.flow(&x0, t) - c).norm() >= r + 0.1 * s.length - 1e-9);
                }
            }
        }
        if family == Family::Lpvds {
            // Obstacles drawn in the box near x* are rejected: the redraw path is taken.
            assert!(redraws > 0, "{family}: no redraw in {scenes} scenes");
        }
    }
}

/// The split of the starts: V(x0) is the least of the obstacles' own values, which is the value
/// of their union (one certified search over the union's h), to the search tolerance.
#[test]
fn the_start_value_is_that_of_the_union_of_the_obstacles() {
    for family in [Family::Spiral, Family::Linear, Family::Lpvds] {
        let b = bench(family, 40, 3);
        let eta = b.settings().eta;
        for index in 0..2 {
            let scene = b.scene(index).unwrap();
            for start in 0..3 {
                let record = b.run_start(&scene, start, &[Method::CbfOnH]).unwrap();
                let x0 = scene.starts[start];
                let union = value(&scene, scene.union().unwrap(), eta, &x0);
                let least = scene
                    .obstacles
                    .iter()
                    .map(|o| value(&scene, Union::new(vec![*o]).unwrap(), eta, &x0))
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(record.value, least, "{family} {index} {start}");
                let tolerance = 1e-6 * b.settings().length;
                assert!(
                    (union - least).abs() <= tolerance,
                    "{family} {index} {start}: {union} vs {least}"
                );
                assert_eq!(record.safe_start(), least >= 0.0);
            }
        }
    }
}

/// The runner's report is the same whether the starts are run in order or shuffled and merged,
/// and a failing or colliding run is kept with what reproduces it.
#[test]
fn reports_merge_in_scene_order_and_keep_reproducible_cases() {
    let b = bench(Family::Spiral, 12, 4);
    let methods = [Method::CbfOnH, Method::CbfOnV];
    let whole = b.run(&methods).unwrap();
    let mut first = liveness::FamilyReport::new(Family::Spiral, &methods);
    let mut second = liveness::FamilyReport::new(Family::Spiral, &methods);
    for index in 0..b.scene_count() {
        let scene = b.scene(index).unwrap();
        let part = if index == 0 { &mut first } else { &mut second };
        part.add_scene(&scene);
        for start in 0..b.starts_in(index) {
            part.add(&b.run_start(&scene, start, &methods).unwrap());
        }
    }
    first.merge(&second);
    assert_eq!(first, whole);
    assert_eq!(whole.starts, 12);
    assert_eq!(b.scene_count(), 2);
    assert_eq!((b.starts_in(0), b.starts_in(1), b.starts_in(2)), (10, 2, 0));
    // CBF-on-V alone collides from some V(x0) < 0 start here; the case reproduces the run.
    let on_v = whole.tally(Method::CbfOnV).unwrap();
    assert!(on_v.all.collided > 0, "{on_v:?}");
    let case = on_v.cases.iter().find(|c| c.run.collided()).unwrap();
    let scene = b.scene(case.scene).unwrap();
    let again = b.run_start(&scene, case.start, &[Method::CbfOnV]).unwrap();
    assert_eq!(again.x0, case.x0);
    assert_eq!(again.runs[0].1, case.run);
    assert!(case.value < 0.0, "CBF-on-V alone keeps V >= 0 starts safe");
}
