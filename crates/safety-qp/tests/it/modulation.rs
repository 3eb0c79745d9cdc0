//! Modulation against the public reference library's 80 points (fixtures/peers).

use ds_models::LinearDs;
use geometry::{Ball, Flower, StarShape};
use nalgebra::{Matrix2, Vector2};
use safety_qp::{ModulationFilter, ModulationSettings, SafetyFilter, TailEffect};
use serde_json::Value;

fn fixture() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/peers/modulation_points.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn v2(v: &Value) -> Vector2<f64> {
    Vector2::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
}

fn check<O>(filter: &ModulationFilter<LinearDs<2>, O>, points: &Value) -> usize
where
    O: geometry::ModulationGeometry<2> + geometry::SafetyFunction<2>,
{
    let mut n = 0;
    for p in points.as_array().unwrap() {
        let x = v2(&p["x"]);
        let out = filter.filter(&x).unwrap();
        assert!((out.nominal - v2(&p["v_initial"])).norm() < 1e-9);
        let expected = v2(&p["v_modulated"]);
        assert!(
            (out.command - expected).norm() < 1e-9,
            "{x:?}: {:?} vs {expected:?}",
            out.command
        );
        n += 1;
    }
    n
}

#[test]
fn modulated_velocity_matches_reference_library() {
    let f = fixture();
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::new(3.0, 0.0)).unwrap();
    let circle = Ball::new(Vector2::zeros(), 1.0).unwrap();
    let flower = Flower {
        mean_radius: 1.0,
        amplitude: 0.3,
        lobes: 4,
        orientation: 0.0,
    };
    let star = StarShape::flower(Vector2::zeros(), flower).unwrap();
    let mut n = 0;
    for (tail, name) in [
        (TailEffect::Removed, "False"),
        (TailEffect::Present, "True"),
    ] {
        let settings = ModulationSettings::default().with_tail_effect(tail);
        let c = ModulationFilter::new(ds.clone(), vec![circle], settings).unwrap();
        n += check(&c, &f["points"][format!("circle_tail_effect_{name}")]);
        let s = ModulationFilter::new(ds.clone(), vec![star], settings).unwrap();
        n += check(&s, &f["points"][format!("star_tail_effect_{name}")]);
    }
    assert_eq!(n, 80);
}

#[test]
fn modulation_keeps_the_boundary_impermeable_with_several_obstacles() {
    // On the boundary of either obstacle the modulated velocity has no inward normal component.
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::new(4.0, 0.0)).unwrap();
    let a = Ball::new(Vector2::new(0.0, 0.0), 1.0).unwrap();
    let b = Ball::new(Vector2::new(0.0, 3.0), 0.8).unwrap();
    for tail_effect in [
        TailEffect::Present,
        TailEffect::Removed,
        TailEffect::Unmodulated,
    ] {
        let filter = ModulationFilter::new(
            ds.clone(),
            vec![a, b],
            ModulationSettings::default().with_tail_effect(tail_effect),
        )
        .unwrap();
        for k in 0..72 {
            let phi = k as f64 * std::f64::consts::TAU / 72.0;
            let dir = Vector2::new(phi.cos(), phi.sin());
            for (ball, n) in [(a, dir), (b, dir)] {
                let x = ball.centre() + ball.radius() * n;
                let out = filter.filter(&x).unwrap();
                assert!(
                    out.command.dot(&n) > -1e-9,
                    "{tail_effect:?}: inward at {x:?}: {:?}",
                    out.command
                );
            }
        }
    }
    assert!(matches!(
        ModulationFilter::<_, Ball<2>>::new(
            ds.clone(),
            vec![],
            ModulationSettings::default().with_tail_effect(TailEffect::Present)
        ),
        Err(safety_qp::Error::NoObstacle)
    ));
}

/// `TailEffect::Unmodulated` against `TailEffect::Present` at `x`: exactly f (u = 0, passthrough)
/// where f . n >= 0, exactly the full modulation where f . n < 0. Returns whether x was behind.
fn unmodulated_or_full<O>(
    ds: &LinearDs<2>,
    obstacle: O,
    x: Vector2<f64>,
    normal: Vector2<f64>,
) -> bool
where
    O: geometry::ModulationGeometry<2> + geometry::SafetyFunction<2> + Copy,
{
    let settings = |tail_effect| ModulationSettings::default().with_tail_effect(tail_effect);
    let paper = ModulationFilter::new(
        ds.clone(),
        vec![obstacle],
        settings(TailEffect::Unmodulated),
    )
    .unwrap()
    .filter(&x)
    .unwrap();
    let full = ModulationFilter::new(ds.clone(), vec![obstacle], settings(TailEffect::Present))
        .unwrap()
        .filter(&x)
        .unwrap();
    let f = paper.nominal;
    if f.dot(&normal) >= 0.0 {
        assert_eq!(paper.command, f, "{x:?}: modulated while moving away");
        assert_eq!(paper.correction, Vector2::zeros());
        assert_eq!(paper.status, safety_qp::FilterStatus::Passthrough);
        true
    } else {
        assert_eq!(
            paper.command, full.command,
            "{x:?}: not the full modulation"
        );
        assert_ne!(paper.command, f, "{x:?}: unmodulated while approaching");
        assert_eq!(paper.status, safety_qp::FilterStatus::Corrected);
        false
    }
}

#[test]
fn unmodulated_variant_is_the_identity_moving_away_and_the_full_modulation_approaching() {
    // A rotating linear DS so f . n takes both signs around each obstacle.
    let a = Matrix2::new(-0.5, -2.0, 2.0, -0.5);
    let ds = LinearDs::new(a, Vector2::new(0.5, -0.3)).unwrap();
    let circle = Ball::new(Vector2::new(1.0, 1.0), 0.6).unwrap();
    let flower = Flower {
        mean_radius: 0.8,
        amplitude: 0.2,
        lobes: 3,
        orientation: 0.4,
    };
    let star = StarShape::flower(Vector2::new(-1.0, 0.5), flower).unwrap();
    let (mut behind, mut ahead) = (0, 0);
    for i in 0..=40 {
        for j in 0..=40 {
            let x = Vector2::new(-3.0 + 0.15 * i as f64, -3.0 + 0.15 * j as f64);
            for outcome in [
                unmodulated_or_full(
                    &ds,
                    circle,
                    x,
                    geometry::ModulationGeometry::normal(&circle, &x),
                ),
                unmodulated_or_full(
                    &ds,
                    star,
                    x,
                    geometry::ModulationGeometry::normal(&star, &x),
                ),
            ] {
                if outcome {
                    behind += 1;
                } else {
                    ahead += 1;
                }
            }
        }
    }
    assert!(
        behind > 500 && ahead > 500,
        "{behind} behind, {ahead} ahead"
    );
}

#[test]
fn unmodulated_variant_counts_a_tangential_flow_as_moving_away() {
    // At x = (0, 2) over the unit circle the flow (3, 0) is tangential: f . n = 0 exactly. The
    // paper's variant leaves it alone; the library's tail-effect rule still stretches it.
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::new(3.0, 2.0)).unwrap();
    let circle = Ball::new(Vector2::zeros(), 1.0).unwrap();
    let x = Vector2::new(0.0, 2.0);
    let command = |tail_effect| {
        ModulationFilter::new(
            ds.clone(),
            vec![circle],
            ModulationSettings::default().with_tail_effect(tail_effect),
        )
        .unwrap()
        .filter(&x)
        .unwrap()
        .command
    };
    assert_eq!(command(TailEffect::Unmodulated), Vector2::new(3.0, 0.0));
    // Gamma = 2: tangential eigenvalue 1 + 1/2.
    assert!((command(TailEffect::Removed) - Vector2::new(4.5, 0.0)).norm() < 1e-12);
    assert!((command(TailEffect::Present) - Vector2::new(4.5, 0.0)).norm() < 1e-12);
}
