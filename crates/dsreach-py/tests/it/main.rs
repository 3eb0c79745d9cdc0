//! The Rust side of the bindings' agreement test: computes V, grad V, tau*, f, J_f, h and filter
//! ticks for fixed inputs with the Rust crates directly (no Python) and checks them against
//! `tests/reference.json`, which `tests/python/test_agreement.py` checks the Python results
//! against. So a change of the Rust results fails here until the file is regenerated
//! (`DSREACH_BLESS=1 cargo test -p dsreach-py`), and a binding that changes a number fails there.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use ds_models::{
    DynamicalSystem, LinearDs, LpvDs, LpvDsParameters, SpiralDs, SpiralSettings, StableNode,
};
use geometry::{Ball, Capsule, SafetyFunction};
use nalgebra::{Matrix2, Matrix3, SVector, Vector2, Vector3};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, RolloutSettings, RolloutValue, SoftminSettings,
    SoftminValue, ValueFunction,
};
use safety_qp::{BarrierFilter, BarrierSettings, Fallback, FilterStatus, SafetyFilter};
use serde_json::{json, Value};

fn fixture(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn rows<const N: usize>(v: &[SVector<f64, N>]) -> Value {
    json!(v.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>())
}

fn values<const N: usize>(v: &impl ValueFunction<N>, states: &[SVector<f64, N>]) -> Value {
    let samples: Vec<_> = states.iter().map(|x| v.evaluate(x).unwrap()).collect();
    json!({
        "states": rows(states),
        "values": samples.iter().map(|s| s.value).collect::<Vec<_>>(),
        "gradients": rows(&samples.iter().map(|s| s.gradient).collect::<Vec<_>>()),
        "times": samples.iter().map(|s| s.minimiser.time).collect::<Vec<_>>(),
    })
}

fn status(s: FilterStatus) -> String {
    match s {
        FilterStatus::Passthrough => "passthrough".into(),
        FilterStatus::Corrected => "corrected".into(),
        FilterStatus::Infeasible {
            fallback: Fallback::Priority { kept },
        } => format!("infeasible:priority:{kept}"),
        FilterStatus::Infeasible {
            fallback: Fallback::Stop,
        } => "infeasible:stop".into(),
    }
}

/// The cases of `tests/python/test_agreement.py`, inputs spelled the same way there.
fn reference() -> Value {
    // spiral_ball: the README's example.
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let ball = Ball::new(Vector2::new(0.0, -1.2), 0.4).unwrap();
    let states2 = [
        Vector2::new(1.5, 0.0),
        Vector2::new(0.0, 1.5),
        Vector2::new(-1.0, 0.5),
        Vector2::new(0.3, -0.3),
        Vector2::new(2.0, 2.0),
    ];
    let closed = ClosedFormValue::new(spiral.clone(), ball, ClosedFormSettings::default()).unwrap();
    let softmin = SoftminValue::new(
        spiral.clone(),
        ball,
        SoftminSettings::default()
            .with_horizon(Horizon::default())
            .with_samples(200)
            .with_sharpness(100.0),
    )
    .unwrap();
    let rollout = RolloutValue::new(spiral.clone(), ball, RolloutSettings::default()).unwrap();

    // linear3_capsule: a non-normal 3-D linear DS around a capsule.
    let a3 = Matrix3::new(-1.0, 0.5, 0.0, -0.5, -1.0, 0.0, 0.0, 0.0, -2.0);
    let linear3 = LinearDs::new(a3, Vector3::zeros()).unwrap();
    let capsule = Capsule::new(
        Vector3::new(1.0, 0.0, 0.5),
        Vector3::new(1.0, 1.0, 0.5),
        0.2,
    )
    .unwrap();
    let states3 = [
        Vector3::new(2.0, 0.5, 1.0),
        Vector3::new(0.5, 2.0, 0.2),
        Vector3::new(-1.0, -1.0, 1.0),
    ];
    let linear3_value =
        ClosedFormValue::new(linear3.clone(), capsule, ClosedFormSettings::default()).unwrap();

    // lpv_rollout: the committed JShape LPV-DS, eta = 1 mm, a ball on the J's path.
    let lpv_parameters: LpvDsParameters<2> =
        serde_json::from_str(&fixture("lpvds_jshape.json")).unwrap();
    let lpv = LpvDs::new(lpv_parameters).unwrap();
    let lpv_ball = Ball::new(Vector2::new(-0.012, -0.008), 0.004).unwrap();
    let mut lpv_settings = RolloutSettings::default();
    lpv_settings.horizon.eta = 1e-3;
    let lpv_value = RolloutValue::new(lpv.clone(), lpv_ball, lpv_settings).unwrap();
    let lpv_states = [
        Vector2::new(0.018, 0.024),
        Vector2::new(0.024, 0.012),
        Vector2::new(-0.02, 0.01),
        Vector2::new(0.0, -0.015),
    ];

    // node_f: the committed JShape Neural ODE.
    let node: StableNode<2> =
        StableNode::new(serde_json::from_str(&fixture("node_jshape.json")).unwrap()).unwrap();

    // barrier_ticks: the default filter on x_dot = -x around two balls (safety-qp's example).
    let linear2 = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    let near = ClosedFormValue::new(
        linear2.clone(),
        Ball::new(Vector2::new(2.0, 0.0), 0.5).unwrap(),
        ClosedFormSettings::default(),
    )
    .unwrap();
    let far = ClosedFormValue::new(
        linear2.clone(),
        Ball::new(Vector2::new(-2.0, 1.0), 0.4).unwrap(),
        ClosedFormSettings::default(),
    )
    .unwrap();
    let filter = BarrierFilter::new(vec![near, far], BarrierSettings::default()).unwrap();
    let ticks_at = [
        Vector2::new(4.0, 0.0),
        Vector2::new(3.5, 0.2),
        Vector2::new(2.6, 0.05),
        Vector2::new(0.0, 3.0),
    ];
    let ticks: Vec<_> = ticks_at.iter().map(|x| filter.filter(x).unwrap()).collect();

    json!({
        "spiral_ball_closed_form": values(&closed, &states2),
        "spiral_ball_softmin": values(&softmin, &states2),
        "spiral_ball_rollout": values(&rollout, &states2),
        "linear3_capsule": values(&linear3_value, &states3),
        "linear3_capsule_h": {
            "states": rows(&states3),
            "values": states3.iter().map(|x| capsule.evaluate(x).value).collect::<Vec<_>>(),
            "gradients": rows(&states3.iter().map(|x| capsule.evaluate(x).gradient).collect::<Vec<_>>()),
        },
        "lpv_rollout": values(&lpv_value, &lpv_states),
        "lpv_f": {
            "states": rows(&lpv_states),
            "velocities": rows(&lpv_states.iter().map(|x| lpv.velocity(x)).collect::<Vec<_>>()),
            "jacobians": lpv_states.iter().map(|x| {
                let j = lpv.jacobian(x);
                vec![vec![j[(0, 0)], j[(0, 1)]], vec![j[(1, 0)], j[(1, 1)]]]
            }).collect::<Vec<_>>(),
            "decay_rate": lpv.certificate().decay_rate(),
        },
        "node_f": {
            "states": rows(&lpv_states),
            "velocities": rows(&lpv_states.iter().map(|x| node.velocity(x)).collect::<Vec<_>>()),
            "decay_rate": node.certificate().decay_rate(),
        },
        "barrier_ticks": {
            "states": rows(&ticks_at),
            "commands": rows(&ticks.iter().map(|t| t.command).collect::<Vec<_>>()),
            "corrections": rows(&ticks.iter().map(|t| t.correction).collect::<Vec<_>>()),
            "statuses": ticks.iter().map(|t| status(t.status)).collect::<Vec<_>>(),
        },
    })
}

/// Equal up to 1e-12 (relative, absolute near 0); strings and structure exactly.
fn close(a: &Value, b: &Value, path: &str) -> Result<(), String> {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= 1e-12 * (1.0 + x.abs().max(y.abs())) {
                Ok(())
            } else {
                Err(format!("{path}: {x} (now) vs {y} (reference.json)"))
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (x, y))| close(x, y, &format!("{path}[{i}]"))),
        (Value::Object(x), Value::Object(y)) if x.len() == y.len() => {
            x.iter().try_for_each(|(k, v)| {
                close(
                    v,
                    y.get(k).ok_or(format!("{path}.{k} missing"))?,
                    &format!("{path}.{k}"),
                )
            })
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} (now) vs {b} (reference.json)")),
    }
}

#[test]
fn reference_json_holds_the_rust_results_the_python_tests_compare_with() {
    let path = format!("{}/tests/reference.json", env!("CARGO_MANIFEST_DIR"));
    let now = reference();
    if std::env::var_os("DSREACH_BLESS").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path)
        .expect("tests/reference.json (regenerate with DSREACH_BLESS=1)");
    let stored: Value = serde_json::from_str(&text).unwrap();
    if let Err(e) = close(&now, &stored, "reference") {
        panic!("{e}; the Rust results changed: regenerate with DSREACH_BLESS=1 cargo test -p dsreach-py");
    }
}

#[test]
fn the_reference_cases_are_not_trivial() {
    // The cases must exercise both signs of V and every filter status a tick can reach here.
    let r = reference();
    let v: Vec<f64> =
        serde_json::from_value(r["spiral_ball_closed_form"]["values"].clone()).unwrap();
    assert!(
        v.iter().any(|v| *v < 0.0) && v.iter().any(|v| *v > 0.0),
        "{v:?}"
    );
    let statuses: Vec<String> =
        serde_json::from_value(r["barrier_ticks"]["statuses"].clone()).unwrap();
    assert!(statuses.contains(&"corrected".to_string()), "{statuses:?}");
    assert!(
        statuses.contains(&"passthrough".to_string()),
        "{statuses:?}"
    );
}
