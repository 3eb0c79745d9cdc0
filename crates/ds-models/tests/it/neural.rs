//! The Neural ODE's networks: convexity and positivity of V_L, the decrease condition everywhere,
//! gradients and Jacobians against finite differences, and rejection of bad weights.

use ds_models::neural::{
    Activation, Dense, IcnnParameters, MlpParameters, ValueNetwork, ValueNetworkParameters,
};
use ds_models::{DynamicalSystem, Error, LyapunovFunction, StableNode, StableNodeParameters};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn dense(rng: &mut SmallRng, inputs: usize, outputs: usize, bias: bool, positive: bool) -> Dense {
    let scale = (2.0 / inputs as f64).sqrt();
    Dense {
        inputs,
        outputs,
        weights: (0..inputs * outputs)
            .map(|_| {
                let w: f64 = rng.random_range(-1.0..1.0) * scale;
                if positive {
                    w.abs()
                } else {
                    w
                }
            })
            .collect(),
        bias: if bias {
            (0..outputs).map(|_| rng.random_range(-0.5..0.5)).collect()
        } else {
            vec![]
        },
    }
}

/// A Neural ODE with random weights (any weights give a stable DS by construction).
fn random_node(seed: u64) -> StableNode<2> {
    let mut rng = SmallRng::seed_from_u64(seed);
    let h = 12;
    let nominal = MlpParameters {
        activation: Activation::Tanh,
        layers: vec![
            dense(&mut rng, 2, h, true, false),
            dense(&mut rng, h, h, true, false),
            dense(&mut rng, h, 2, true, false),
        ],
    };
    let lyapunov = IcnnParameters {
        passthrough: vec![
            dense(&mut rng, 2, h, true, false),
            dense(&mut rng, 2, h, true, false),
            dense(&mut rng, 2, 1, true, false),
        ],
        hidden: vec![
            dense(&mut rng, h, h, false, true),
            dense(&mut rng, h, 1, false, true),
        ],
    };
    StableNode::new(StableNodeParameters {
        attractor: vec![0.3, -0.2],
        scale: 2.0,
        decay_rate: 0.8,
        epsilon: 0.01,
        smoothing: 0.1,
        nominal,
        lyapunov,
    })
    .unwrap()
}

/// The trained JShape model committed under fixtures/ (made by `cargo xtask train-node`).
fn trained() -> StableNode<2> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/node_jshape.json"
    );
    let p: StableNodeParameters =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    StableNode::new(p).unwrap()
}

fn sample(rng: &mut SmallRng, centre: &Vector2<f64>, radius: f64) -> Vector2<f64> {
    centre
        + Vector2::new(
            rng.random_range(-radius..radius),
            rng.random_range(-radius..radius),
        )
}

#[test]
fn icnn_is_convex_and_lyapunov_function_positive_definite() {
    for ds in [random_node(1), random_node(2), trained()] {
        let c = ds.certificate();
        let x_star = *ds.attractor();
        let r = 3.0 * ds.parameters().scale;
        let icnn = ds.lyapunov().icnn();
        assert!(icnn
            .parameters()
            .hidden
            .iter()
            .all(|u| u.weights.iter().all(|w| *w >= 0.0)));
        assert!(c.lyapunov(&x_star).abs() < 1e-15);
        let mut rng = SmallRng::seed_from_u64(5);
        let mut g = [0.0; 2];
        for _ in 0..10_000 {
            let (a, b) = (sample(&mut rng, &x_star, r), sample(&mut rng, &x_star, r));
            let t: f64 = rng.random_range(0.0..1.0);
            let m = a * t + b * (1.0 - t);
            // g and V_L are convex: below the chord.
            let ga = icnn.value_and_gradient(a.as_slice(), &mut g).unwrap();
            let gb = icnn.value_and_gradient(b.as_slice(), &mut g).unwrap();
            let gm = icnn.value_and_gradient(m.as_slice(), &mut g).unwrap();
            assert!(gm <= t * ga + (1.0 - t) * gb + 1e-12 * (1.0 + ga.abs() + gb.abs()));
            let (va, vb, vm) = (c.lyapunov(&a), c.lyapunov(&b), c.lyapunov(&m));
            assert!(vm <= t * va + (1.0 - t) * vb + 1e-12 * (1.0 + va + vb));
            // Positive away from x*, at least c1 |x - x*|^2.
            let e2 = (a - x_star).norm_squared();
            assert!(va > 0.0 && va >= c.c1() * e2 * (1.0 - 1e-12), "{va} {e2}");
        }
    }
}

#[test]
fn decrease_condition_holds_at_10k_points() {
    for ds in [random_node(3), random_node(4), trained()] {
        let c = ds.certificate();
        let alpha = c.decay_rate();
        let mut rng = SmallRng::seed_from_u64(9);
        let mut projected = 0;
        for _ in 0..10_000 {
            let x = sample(&mut rng, ds.attractor(), 3.0 * ds.parameters().scale);
            let (v, g) = c.lyapunov_and_gradient(&x);
            let f = ds.velocity(&x);
            let residual = g.dot(&f) + alpha * v;
            assert!(
                residual <= 1e-12 * (1.0 + g.norm() * f.norm() + v),
                "{residual} at {x}"
            );
            if (f - ds.nominal_velocity(&x)).norm() > 0.0 {
                projected += 1;
            }
        }
        // The projection was needed somewhere: the test is not vacuous.
        assert!(projected > 0);
        assert_eq!(ds.velocity(ds.attractor()), Vector2::zeros());
    }
}

#[test]
fn gradients_and_jacobian_match_finite_differences() {
    for ds in [random_node(6), trained()] {
        let c = ds.certificate();
        let mut rng = SmallRng::seed_from_u64(13);
        let s = ds.parameters().scale;
        let h = 1e-6 * s;
        for _ in 0..300 {
            let x = sample(&mut rng, ds.attractor(), 2.0 * s);
            let (_, g) = c.lyapunov_and_gradient(&x);
            let j = ds.jacobian(&x);
            let (f, j2) = ds.velocity_and_jacobian(&x);
            assert!((f - ds.velocity(&x)).norm() <= 1e-14 * (1.0 + f.norm()));
            assert_eq!(j, j2);
            for k in 0..2 {
                let mut e = Vector2::zeros();
                e[k] = h;
                let fd_v = (c.lyapunov(&(x + e)) - c.lyapunov(&(x - e))) / (2.0 * h);
                assert!(
                    (fd_v - g[k]).abs() <= 1e-5 * (1.0 + g.norm()),
                    "{fd_v} {}",
                    g[k]
                );
                let fd_f = (ds.velocity(&(x + e)) - ds.velocity(&(x - e))) / (2.0 * h);
                let err = (fd_f - j.column(k)).norm();
                // The projection switches on a surface where f has a kink: skip samples
                // that straddle it (their one-sided Jacobians differ).
                let straddles = {
                    let on =
                        |y: &Vector2<f64>| (ds.velocity(y) - ds.nominal_velocity(y)).norm() > 0.0;
                    on(&(x + e)) != on(&(x - e))
                };
                if !straddles {
                    assert!(err <= 1e-5 * (1.0 + j.norm()), "{err} at {x}");
                }
            }
        }
    }
}

#[test]
fn sphere_minimum_bounds_the_lyapunov_function_on_the_sphere() {
    for ds in [random_node(7), trained()] {
        let c = ds.certificate();
        for radius in [1e-3, 1e-2, 0.5 * ds.parameters().scale] {
            let level = c.terminal_level(radius);
            let by_function = ds.lyapunov().sphere_minimum(radius);
            assert!(
                level >= c.c1() * radius * radius * (1.0 - 1e-8)
                    && level >= by_function * (1.0 - 1e-12)
            );
            let mut min = f64::INFINITY;
            for i in 0..20_000 {
                let t = i as f64 / 20_000.0 * std::f64::consts::TAU;
                let x = ds.attractor() + radius * Vector2::new(t.cos(), t.sin());
                min = min.min(c.lyapunov(&x));
            }
            // A lower bound of the minimum, and a tight one.
            assert!(level <= min, "{level} > {min}");
            assert!(level >= min * (1.0 - 1e-6), "{level} << {min}");
        }
    }
}

#[test]
fn value_network_gradient_matches_finite_differences() {
    let mut rng = SmallRng::seed_from_u64(21);
    let network = ValueNetwork::<2>::new(ValueNetworkParameters {
        centre: vec![0.1, 0.2],
        scale: 0.5,
        output_scale: 0.03,
        network: MlpParameters {
            activation: Activation::Tanh,
            layers: vec![
                dense(&mut rng, 2, 16, true, false),
                dense(&mut rng, 16, 16, true, false),
                dense(&mut rng, 16, 1, true, false),
            ],
        },
    })
    .unwrap();
    for _ in 0..200 {
        let x = sample(&mut rng, &Vector2::new(0.1, 0.2), 1.0);
        let (_, g) = network.value_and_gradient(&x);
        for k in 0..2 {
            let mut e = Vector2::zeros();
            e[k] = 1e-6;
            let fd = (network.value_and_gradient(&(x + e)).0
                - network.value_and_gradient(&(x - e)).0)
                / 2e-6;
            assert!(
                (fd - g[k]).abs() <= 1e-7 * (1.0 + g.norm()),
                "{fd} {}",
                g[k]
            );
        }
    }
}

#[test]
fn bad_weights_are_rejected_with_typed_errors() {
    let ds = random_node(8);
    let good = ds.parameters().clone();
    let mut negative = good.clone();
    negative.lyapunov.hidden[0].weights[3] = -0.1;
    assert!(matches!(
        StableNode::<2>::new(negative),
        Err(Error::NegativeIcnnWeight { layer: 1, .. })
    ));
    let mut nan = good.clone();
    nan.nominal.layers[1].weights[0] = f64::NAN;
    assert!(matches!(
        StableNode::<2>::new(nan),
        Err(Error::NotFinite { .. })
    ));
    let mut short = good.clone();
    short.nominal.layers[1].weights.pop();
    assert!(matches!(
        StableNode::<2>::new(short),
        Err(Error::NetworkShape { .. })
    ));
    let mut chain = good.clone();
    chain.nominal.layers.remove(0);
    assert!(matches!(
        StableNode::<2>::new(chain),
        Err(Error::NetworkShape { .. })
    ));
    let mut dim = good.clone();
    dim.attractor.push(0.0);
    assert!(matches!(
        StableNode::<2>::new(dim),
        Err(Error::NetworkShape { .. })
    ));
    let mut rate = good.clone();
    rate.decay_rate = 0.0;
    assert!(matches!(
        StableNode::<2>::new(rate),
        Err(Error::NotPositive { .. })
    ));
    let mut wide = good;
    wide.nominal.layers[0] = Dense {
        inputs: 2,
        outputs: 65,
        weights: vec![0.0; 130],
        bias: vec![0.0; 65],
    };
    assert!(matches!(
        StableNode::<2>::new(wide),
        Err(Error::NetworkShape { .. })
    ));
}

#[test]
fn slices_of_the_wrong_length_are_rejected() {
    let ds = random_node(11);
    let icnn = ds.lyapunov().icnn();
    let mut g = [0.0; 3];
    assert!(matches!(
        icnn.value_and_gradient(&[0.0; 3], &mut g),
        Err(Error::NetworkShape { .. })
    ));
    let mlp = ds_models::neural::Mlp::new(ds.parameters().nominal.clone()).unwrap();
    let mut out = [0.0; 2];
    assert!(mlp.forward(&[0.0; 2], &mut out).is_ok());
    assert!(matches!(
        mlp.forward(&[0.0; 70], &mut out),
        Err(Error::NetworkShape { .. })
    ));
    // Two outputs: no scalar gradient.
    assert!(matches!(
        mlp.value_and_gradient(&[0.0; 2], &mut [0.0; 2]),
        Err(Error::NetworkShape { .. })
    ));
}

#[test]
fn weights_round_trip_through_json() {
    let ds = random_node(10);
    let text = serde_json::to_string(ds.parameters()).unwrap();
    let back: StableNodeParameters = serde_json::from_str(&text).unwrap();
    assert_eq!(&back, ds.parameters());
    let again = StableNode::<2>::new(back).unwrap();
    let x = Vector2::new(0.7, 0.1);
    assert_eq!(again.velocity(&x), ds.velocity(&x));
}
