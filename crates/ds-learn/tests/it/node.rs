//! The Neural ODE learners: determinism, the committed JShape model's convergence from every
//! demonstration start, and the value network's sign agreement in a small training run.

use crate::jshape;
use ds_learn::evaluation::evaluate;
use ds_learn::{
    fit_stable_node, fit_value_network, Error, NodeSettings, Trajectory, ValueNetSettings,
};
use ds_models::{DynamicalSystem, LinearDs, StableNode, StableNodeParameters};
use geometry::Ball;
use nalgebra::{Matrix2, Vector2};
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};

fn committed() -> StableNode<2> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/node_jshape.json"
    );
    let p: StableNodeParameters =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    StableNode::new(p).unwrap()
}

#[test]
fn committed_node_converges_from_every_demonstration_start() {
    let Some((demos, dt)) = jshape() else {
        return;
    };
    let ds = committed();
    let e = evaluate(&ds, &demos, dt, 1e-3).unwrap();
    assert!(
        e.converged,
        "worst final distance {}",
        e.worst_final_distance
    );
    // The reproduction quality recorded in docs/benchmarks.md (2.95 mm), with headroom.
    assert!(e.rmse < 4e-3 && e.velocity_error < 6e-3, "{e:?}");
}

#[test]
fn node_training_is_deterministic_and_stable_by_construction() {
    let Some((demos, _)) = jshape() else {
        return;
    };
    let settings = NodeSettings::default()
        .with_hidden(8)
        .with_iterations(60)
        .with_stride(40);
    let mut losses = Vec::new();
    let a = fit_stable_node(&demos, Vector2::zeros(), &settings, &mut |p| {
        losses.push(p.loss)
    })
    .unwrap();
    let b = fit_stable_node(&demos, Vector2::zeros(), &settings, &mut |_| {}).unwrap();
    assert_eq!(a.parameters, b.parameters);
    assert_eq!(a.loss, b.loss);
    // Progress reported before the first step (the initial loss) and after the last (the final
    // loss).
    assert_eq!(losses.len(), 2, "{losses:?}");
    assert_eq!(losses[1], a.loss);
    // Training lowers the loss: 0.351 -> 0.180 (a factor 0.51) in these 60 steps when measured;
    // the bound leaves room for rounding differences across platforms, not for a trainer that
    // does not train.
    assert!(a.loss < 0.6 * losses[0], "{losses:?}");
    // Another seed gives other weights.
    let c = fit_stable_node(
        &demos,
        Vector2::zeros(),
        &settings.with_seed(8),
        &mut |_| {},
    )
    .unwrap();
    assert_ne!(a.parameters, c.parameters);
    // Stable whatever the training: the decrease condition at demonstration states.
    let cert = a.ds.certificate();
    for x in demos.iter().flat_map(|d| d.positions.iter().step_by(25)) {
        let (v, g) = cert.lyapunov_and_gradient(x);
        assert!(g.dot(&a.ds.velocity(x)) + cert.decay_rate() * v <= 1e-12);
    }
}

#[test]
fn node_training_rejects_bad_input() {
    let Some((demos, _)) = jshape() else {
        return;
    };
    let bad = NodeSettings::default().with_decay_rate(-1.0);
    assert!(matches!(
        fit_stable_node(&demos, Vector2::zeros(), &bad, &mut |_| {}),
        Err(Error::OutOfRange { what: "decay_rate", value, .. }) if value == -1.0
    ));
    let mut nan = demos[..1].to_vec();
    nan[0].positions[3].x = f64::NAN;
    assert!(matches!(
        fit_stable_node(
            &nan,
            Vector2::zeros(),
            &NodeSettings::default(),
            &mut |_| {}
        ),
        Err(Error::NonFiniteSample {
            demonstration: 0,
            sample: 3,
            quantity: "position",
            ..
        })
    ));
    let few = vec![Trajectory {
        positions: vec![Vector2::new(1.0, 0.0); 3],
        velocities: vec![Vector2::zeros(); 3],
    }];
    assert!(matches!(
        fit_stable_node(
            &few,
            Vector2::zeros(),
            &NodeSettings::default(),
            &mut |_| {}
        ),
        Err(Error::TooFewSamples { .. })
    ));
    assert!(matches!(
        fit_value_network(
            &[Vector2::zeros(); 20],
            &[0.0; 19],
            &ValueNetSettings::default(),
            &mut |_| {}
        ),
        Err(Error::SizeMismatch {
            expected: 20,
            found: 19,
            ..
        })
    ));
}

fn grid(n: usize, lo: f64, hi: f64) -> Vec<Vector2<f64>> {
    let mut out = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let t = |k: usize| lo + (hi - lo) * k as f64 / (n - 1) as f64;
            out.push(Vector2::new(t(i), t(j)));
        }
    }
    out
}

/// A small regression made here: V of x_dot = -(x - x*) past a ball (closed form) on a 40 x 40
/// grid, clipped at one radius as in `reproduce-paper`; the held-out 29 x 29 grid sits between
/// the training nodes.
#[test]
fn value_network_sign_agreement_on_held_out_points_is_at_least_99_percent() {
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    let ball = Ball::new(Vector2::new(1.37, 0.61), 0.5).unwrap();
    let exact = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
    let v = |x: &Vector2<f64>| exact.evaluate(x).unwrap().value;
    let train = grid(40, -3.0, 3.0);
    let targets: Vec<f64> = train.iter().map(|x| v(x).min(ball.radius())).collect();
    let settings = ValueNetSettings::default()
        .with_hidden(16)
        .with_iterations(3000)
        .with_learning_rate(1e-2)
        .with_seed(3);
    let fit = fit_value_network(&train, &targets, &settings, &mut |_| {}).unwrap();
    let again = fit_value_network(&train, &targets, &settings, &mut |_| {}).unwrap();
    assert_eq!(fit.network, again.network, "deterministic for a seed");
    let step = 6.0 / 29.0;
    let held: Vec<Vector2<f64>> = grid(29, -3.0 + 0.5 * step, 3.0 - 0.5 * step);
    let mut agree = 0;
    let mut unsafe_count = 0;
    for x in &held {
        let exact = v(x);
        let learned = fit.network.value_and_gradient(x).0;
        agree += usize::from((learned >= 0.0) == (exact >= 0.0));
        unsafe_count += usize::from(exact < 0.0);
    }
    let rate = agree as f64 / held.len() as f64;
    // Not vacuous: a good share of the held-out points is unsafe.
    assert!(unsafe_count > 50, "{unsafe_count}");
    assert!(rate >= 0.99, "sign agreement {rate}");
}
