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
        let settings = ModulationSettings { tail_effect: tail };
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
    let filter = ModulationFilter::new(
        ds.clone(),
        vec![a, b],
        ModulationSettings {
            tail_effect: TailEffect::Present,
        },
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
                "inward at {x:?}: {:?}",
                out.command
            );
        }
    }
    assert!(matches!(
        ModulationFilter::<_, Ball<2>>::new(
            ds.clone(),
            vec![],
            ModulationSettings {
                tail_effect: TailEffect::Present
            }
        ),
        Err(safety_qp::Error::NoObstacle)
    ));
}
