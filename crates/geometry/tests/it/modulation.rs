//! Gamma, normal and reference direction against the public reference library
//! (fixtures/peers/modulation_points.json, see fixtures/peers/README.md).

use geometry::{Ball, Flower, ModulationGeometry, StarShape};
use nalgebra::Vector2;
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

fn check(geometry: &impl ModulationGeometry<2>, points: &Value) -> usize {
    let mut n = 0;
    for p in points.as_array().unwrap() {
        let x = v2(&p["x"]);
        let gamma = p["gamma"].as_f64().unwrap();
        assert!((geometry.gamma(&x) - gamma).abs() < 1e-9, "gamma at {x:?}");
        assert!(
            (geometry.normal(&x) - v2(&p["normal"])).norm() < 1e-9,
            "normal at {x:?}"
        );
        assert!(
            (geometry.reference_direction(&x) - v2(&p["reference_direction"])).norm() < 1e-9,
            "reference direction at {x:?}"
        );
        n += 1;
    }
    n
}

#[test]
fn gamma_normal_reference_match_reference_library() {
    let f = fixture();
    let circle = Ball::new(Vector2::zeros(), 1.0).unwrap();
    let star = StarShape::flower(
        Vector2::zeros(),
        Flower {
            mean_radius: 1.0,
            amplitude: 0.3,
            lobes: 4,
            orientation: 0.0,
        },
    )
    .unwrap();
    let mut n = 0;
    for tail in ["False", "True"] {
        n += check(&circle, &f["points"][format!("circle_tail_effect_{tail}")]);
        n += check(&star, &f["points"][format!("star_tail_effect_{tail}")]);
    }
    assert_eq!(n, 80);
}
