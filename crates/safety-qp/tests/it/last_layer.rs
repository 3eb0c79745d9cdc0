//! The last-layer projection (Eqs. node-clf, node-cbf) on the trained JShape Neural ODE: without
//! an active CBF it is the NODE itself; with one it equals the velocity-space minimum-norm QP on
//! the same two rows; the additive filters on the NODE allocate nothing per tick.

use crate::alloc::allocations;
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{DynamicalSystem, StableNode, StableNodeParameters};
use geometry::Ball;
use nalgebra::{SVector, Vector2};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{LearnedValue, Minimiser, MinimiserKind, ValueFunction, ValueSample};
use safety_qp::{
    solve_small, Constraint, FilterStatus, InfeasiblePolicy, LastLayerFilter, LastLayerSettings,
    SafetyFilter, StackedFilter, StackedSettings,
};

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn node() -> StableNode<2> {
    StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap()
}

fn learned() -> LearnedValue<2> {
    LearnedValue::new(
        ValueNetwork::new(fixture::<ValueNetworkParameters>("value_jshape.json")).unwrap(),
    )
}

/// V(x) = c (||x - p|| - r): a value with an analytic gradient, scaled to be active or not.
struct Distance {
    centre: Vector2<f64>,
    radius: f64,
    scale: f64,
}

impl ValueFunction<2> for Distance {
    fn evaluate(&self, x: &SVector<f64, 2>) -> Result<ValueSample<2>, reach_value::Error> {
        let d = x - self.centre;
        Ok(ValueSample {
            value: self.scale * (d.norm() - self.radius),
            gradient: self.scale * d / d.norm(),
            minimiser: Minimiser {
                time: 0.0,
                kind: MinimiserKind::Start,
                tie: false,
                head_on: false,
            },
            horizon: 0.0,
        })
    }
}

fn last_layer_settings() -> LastLayerSettings {
    LastLayerSettings::default()
        .with_value_gain(1.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}

fn states(n: usize) -> Vec<Vector2<f64>> {
    let mut rng = SmallRng::seed_from_u64(17);
    (0..n)
        .map(|_| {
            Vector2::new(
                rng.random_range(-0.01..0.035),
                rng.random_range(-0.03..0.03),
            )
        })
        .collect()
}

#[test]
fn without_the_cbf_row_the_projection_is_the_stable_node() {
    let ds = node();
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    // A value far above zero with a small gradient: node-cbf never binds.
    let safe = Distance {
        centre: Vector2::new(5.0, 5.0),
        radius: 0.0,
        scale: 1e-3,
    };
    let filter = LastLayerFilter::new(&ds, &safe, ball, last_layer_settings()).unwrap();
    let mut projected = 0;
    for x in states(2000) {
        let tick = filter.filter(&x).unwrap();
        let f = ds.velocity(&x);
        assert!(
            (tick.command - f).norm() <= 1e-12 * (1.0 + f.norm()),
            "{} vs {f} at {x}",
            tick.command
        );
        assert_eq!(tick.status, FilterStatus::Passthrough);
        if (f - ds.nominal_velocity(&x)).norm() > 0.0 {
            projected += 1;
        }
    }
    // Manek and Kolter's projection was active at some of the states.
    assert!(projected > 100, "{projected}");
}

#[test]
fn weight_space_projection_equals_the_velocity_space_qp() {
    let ds = node();
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let value = Distance {
        centre: Vector2::new(0.009, -0.0195),
        radius: 0.012,
        scale: 1.0,
    };
    let filter = LastLayerFilter::new(&ds, &value, ball, last_layer_settings()).unwrap();
    let (mut corrected, mut infeasible) = (0, 0);
    let c = ds.certificate();
    for x in states(2000) {
        let tick = filter.filter(&x).unwrap();
        let fhat = ds.nominal_velocity(&x);
        let v = value.evaluate(&x).unwrap();
        let (vl, gl) = c.lyapunov_and_gradient(&x);
        let rows = [
            Constraint {
                normal: v.gradient,
                slack: 0.0,
                bound: -(v.gradient.dot(&fhat) + v.value),
            },
            Constraint {
                normal: -gl,
                slack: 0.0,
                bound: gl.dot(&fhat) + c.decay_rate() * vl,
            },
        ];
        match solve_small(&rows, None) {
            Some(s) => {
                let command = fhat + s.correction;
                let err = (tick.command - command).norm();
                let cos = rows[0].normal.dot(&rows[1].normal)
                    / (rows[0].normal.norm() * rows[1].normal.norm());
                // Nearly opposite rows amplify rounding by 1 / (1 - cos^2).
                let condition = 1.0 / (1.0 - cos * cos).max(1e-300);
                assert!(
                    err <= 1e-12 * condition.max(1e3) * (1.0 + command.norm()),
                    "{err} at {x}: {command} vs {}, cos {cos}, {:?} {:?}",
                    tick.command,
                    s,
                    tick.status
                );
                // Both rows hold at the command.
                let tol = |g: &Vector2<f64>| 1e-10 * (1.0 + g.norm() * tick.command.norm());
                assert!(v.gradient.dot(&tick.command) + v.value >= -tol(&v.gradient));
                assert!(gl.dot(&tick.command) + c.decay_rate() * vl <= tol(&gl));
                if tick.status == FilterStatus::Corrected {
                    corrected += 1;
                }
            }
            None => {
                infeasible += 1;
                assert!(matches!(tick.status, FilterStatus::Infeasible { .. }));
            }
        }
    }
    assert!(corrected > 100, "{corrected}");
    // The CLF and CBF rows do conflict at some states (the fallback keeps node-cbf).
    assert_eq!(infeasible, 0);
}

#[test]
fn conflicting_rows_keep_node_cbf() {
    // V = 10 (||x - x*|| - 5 cm) < 0 near the attractor: raising V means moving away from x*,
    // which the CLF row forbids. The rows conflict, and the priority fallback keeps node-cbf.
    let ds = node();
    let value = Distance {
        centre: *ds.attractor(),
        radius: 0.05,
        scale: 10.0,
    };
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let filter = LastLayerFilter::new(&ds, &value, ball, last_layer_settings()).unwrap();
    let mut conflicts = 0;
    for x in states(400) {
        let tick = filter.filter(&x).unwrap();
        let v = value.evaluate(&x).unwrap();
        if let FilterStatus::Infeasible { fallback } = tick.status {
            conflicts += 1;
            assert_eq!(fallback, safety_qp::Fallback::Priority { kept: 1 });
            let margin = v.gradient.dot(&tick.command) + v.value;
            assert!(margin >= -1e-9 * (1.0 + v.gradient.norm() * tick.command.norm()));
        }
    }
    assert!(conflicts > 100, "{conflicts}");
}

#[test]
fn neural_ode_filter_ticks_do_not_allocate() {
    let ds = node();
    let value = learned();
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let last_layer = LastLayerFilter::new(&ds, &value, ball, last_layer_settings()).unwrap();
    let stacked = StackedFilter::new(
        &ds,
        &value,
        ball,
        StackedSettings::default()
            .with_value_gain(1.0)
            .with_safety_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    let xs = states(200);
    let (_, n) = allocations(|| {
        for x in &xs {
            last_layer.filter(x).unwrap();
            stacked.filter(x).unwrap();
            ds.velocity_and_jacobian(x);
        }
    });
    assert_eq!(n, 0);
}
