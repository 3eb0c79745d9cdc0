//! The LieFlow DS as a `Flow`: the sensitivity against central differences of the flow, the
//! window bounds on sampled windows of random weights, the flow's semigroup property and the
//! sampled flow.

use super::lieflow::random_parameters;
use ds_models::lieflow::LieFlowDs;
use ds_models::{DynamicalSystem, Flow, FlowWindow};
use nalgebra::Vector6;
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn state(rng: &mut SmallRng) -> Vector6<f64> {
    Vector6::from_fn(|k, _| {
        if k < 3 {
            rng.random_range(-0.4..0.4)
        } else {
            rng.random_range(-2.0..2.0)
        }
    })
}

/// Asserts that `window` holds on the flow from y at `steps + 1` points of [0, width]:
/// ||phi_s(y) - y|| <= radius + `slack`, ||f(phi_s y)|| <= speed and ||J_f f|| (the path's exact
/// acceleration) <= acceleration. Returns the largest ratio of each to its bound.
fn assert_window_holds(
    ds: &LieFlowDs,
    y: &Vector6<f64>,
    width: f64,
    window: &FlowWindow,
    steps: usize,
    slack: f64,
    what: &str,
) -> [f64; 3] {
    let mut ratios = [0.0f64; 3];
    for k in 0..=steps {
        let z = Flow::flow(ds, y, width * k as f64 / steps as f64);
        let (f, j) = ds.velocity_and_jacobian(&z);
        let (r, speed, a) = ((z - y).norm(), f.norm(), (j * f).norm());
        assert!(
            r <= window.radius + slack,
            "{what}: radius {r} > {}",
            window.radius
        );
        assert!(
            speed <= window.speed,
            "{what}: speed {speed} > {}",
            window.speed
        );
        assert!(
            a <= window.acceleration,
            "{what}: acceleration {a} > {}",
            window.acceleration
        );
        for (ratio, value) in ratios.iter_mut().zip([
            r / window.radius,
            speed / window.speed,
            a / window.acceleration,
        ]) {
            *ratio = ratio.max(value);
        }
    }
    ratios
}

#[test]
fn sensitivity_matches_central_differences_of_the_flow() {
    let mut rng = SmallRng::seed_from_u64(21);
    let mut worst: f64 = 0.0;
    for seed in 0..4 {
        let ds = LieFlowDs::new(random_parameters(100 + seed)).unwrap();
        for _ in 0..50 {
            let x = state(&mut rng);
            let tau = rng.random_range(0.0..6.0);
            let (xt, s) = ds.flow_and_sensitivity(&x, tau);
            assert!((xt - Flow::flow(&ds, &x, tau)).norm() < 1e-14);
            assert!((s - ds.sensitivity(&x, tau)).norm() == 0.0);
            let h = 1e-6;
            for c in 0..6 {
                let mut e = Vector6::zeros();
                e[c] = h;
                let fd =
                    (Flow::flow(&ds, &(x + e), tau) - Flow::flow(&ds, &(x - e), tau)) / (2.0 * h);
                let err = (fd - s.column(c)).norm() / (1.0 + s.column(c).norm());
                worst = worst.max(err);
            }
        }
        // S(0) = I.
        let x = state(&mut rng);
        assert!((ds.sensitivity(&x, 0.0) - nalgebra::Matrix6::identity()).norm() < 1e-12);
    }
    assert!(worst < 1e-7, "worst relative error {worst:e}");
}

/// On random windows of random weights, at 400 points of [0, w]: ||phi_s(y) - y|| <= radius,
/// ||f(phi_s y)|| <= speed and ||J_f f|| (the path's exact acceleration) <= acceleration.
#[test]
fn window_bounds_hold_on_sampled_windows() {
    let mut rng = SmallRng::seed_from_u64(22);
    let (mut ratio_r, mut ratio_f, mut ratio_a) = (0.0f64, 0.0f64, 0.0f64);
    for seed in 0..6 {
        let ds = LieFlowDs::new(random_parameters(200 + seed)).unwrap();
        let scale = ds.time_scale();
        assert_eq!(scale, 0.125 / ds.rate());
        for _ in 0..60 {
            let y = state(&mut rng) * rng.random_range(0.01..2.0);
            let width = scale * rng.random_range(0.001..24.0);
            let window = ds.window(&y, width);
            assert!(window.radius.is_finite() && window.acceleration.is_finite());
            let [r, f, a] = assert_window_holds(&ds, &y, width, &window, 400, 1e-13, "random");
            ratio_r = ratio_r.max(r);
            ratio_f = ratio_f.max(f);
            ratio_a = ratio_a.max(a);
        }
    }
    // Not vacuous (the bounds are global Lipschitz constants, so loose, but not absurdly).
    assert!(
        ratio_r > 1e-2 && ratio_f > 1e-2 && ratio_a > 1e-4,
        "{ratio_r} {ratio_f} {ratio_a}"
    );
    // A non-finite state gives NaN bounds, which never certify.
    let ds = LieFlowDs::new(random_parameters(1)).unwrap();
    assert!(ds.window(&Vector6::repeat(f64::NAN), 1.0).radius.is_nan());
}

/// The local bounds of psi^-1 on latent balls: ||D psi^-1|| at sampled points of the ball (the
/// inverse of J_psi there) is below L, and L is below the global bound; the second difference
/// of psi^-1 along random directions at points of the ball is below M.
#[test]
fn inverse_bounds_on_latent_balls_hold() {
    let mut rng = SmallRng::seed_from_u64(24);
    let (mut ratio, mut ratio_m): (f64, f64) = (0.0, 0.0);
    for seed in 0..4 {
        let ds = LieFlowDs::new(random_parameters(400 + seed)).unwrap();
        let psi = ds.bijection();
        for _ in 0..100 {
            let centre = Vector6::from_fn(|_, _| rng.random_range(-3.0..3.0));
            let radius = rng.random_range(0.0..2.0);
            let (l, m) = psi.inverse_bounds_on_ball(&centre, radius);
            assert!(l <= psi.inverse_lipschitz() * (1.0 + 1e-6) && m.is_finite());
            for _ in 0..20 {
                let v: Vector6<f64> = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let u = centre + v * (radius / v.norm().max(1.0));
                let (_, j) = psi.forward_with_jacobian(&psi.inverse(&u));
                let inverse: nalgebra::Matrix6<f64> = j.try_inverse().unwrap();
                let norm = inverse.svd(false, false).singular_values[0];
                assert!(norm <= l, "{norm} > {l}");
                ratio = ratio.max(norm / l);
                // M against the second difference of psi^-1 along a unit direction d
                // (D^2 psi^-1(u)[d, d] to O(h^2)), inside the ball.
                let d = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
                let h = 1e-3 * radius.max(1e-3);
                let w = centre + (u - centre) * (1.0 - 2.0 * h / radius.max(h));
                let second = (psi.inverse(&(w + d * h)) - 2.0 * psi.inverse(&w)
                    + psi.inverse(&(w - d * h)))
                    / (h * h);
                assert!(
                    second.norm() <= m * (1.0 + 1e-3) + 1e-4,
                    "{} > {m}",
                    second.norm()
                );
                ratio_m = ratio_m.max(second.norm() / m);
            }
        }
    }
    assert!(ratio > 0.1, "{ratio}");
    // The local curvature bound is not vacuous either.
    assert!(ratio_m > 0.01, "{ratio_m}");
}

#[test]
fn flow_composes_and_samples_agree() {
    let mut rng = SmallRng::seed_from_u64(23);
    let ds = LieFlowDs::new(random_parameters(300)).unwrap();
    for _ in 0..500 {
        let x = state(&mut rng);
        let (s, t) = (rng.random_range(0.0..4.0), rng.random_range(0.0..4.0));
        let twice = Flow::flow(&ds, &Flow::flow(&ds, &x, s), t);
        let once = Flow::flow(&ds, &x, s + t);
        assert!((twice - once).norm() < 1e-11, "{}", (twice - once).norm());
    }
    let x = state(&mut rng);
    let mut seen = 0;
    ds.sample_flow(&x, 0.3, 20, &mut |k, y| {
        assert!((y - Flow::flow(&ds, &x, k as f64 * 0.3)).norm() < 1e-12);
        seen += 1;
        std::ops::ControlFlow::Continue(())
    });
    assert_eq!(seen, 20);
}

/// The rollout API (one latent point psi(x) per rollout, one inverse pass per point) against
/// the plain flow: the state and velocity of every point agree with `flow` and `velocity` there,
/// its window bounds with `window` at its state (and hold on sampled windows of the path from
/// it), its sensitivity (with and without the origin's J_psi) with `sensitivity`; the sampled
/// rollout gives the same points. Also for a bijection deeper than a point's data (12 layers:
/// the last four use their global slope bound, so its windows are looser but still bounds).
#[test]
fn rollout_points_agree_with_the_plain_flow() {
    let mut rng = SmallRng::seed_from_u64(25);
    let (mut worst_window, mut worst_sensitivity) = (0.0f64, 0.0f64);
    let mut deep = random_parameters(510);
    deep.layers.extend(random_parameters(511).layers);
    assert!(deep.layers.len() > (ds_models::ROLLOUT_DATA - 1) / 4);
    for seed in 0..5 {
        let ds = LieFlowDs::new(if seed == 4 {
            deep.clone()
        } else {
            random_parameters(500 + seed)
        })
        .unwrap();
        for _ in 0..40 {
            let x = state(&mut rng);
            let plain = ds.rollout_origin(&x, false);
            let with_jacobian = ds.rollout_origin(&x, true);
            assert_eq!(plain.coordinates, ds.bijection().forward(&x));
            assert!(plain.jacobian.is_none() && with_jacobian.jacobian.is_some());
            let start = ds.rollout_point(&plain, &unused_point(&x), 0.0);
            assert_eq!(start.state, x);
            assert!((start.velocity - ds.velocity(&x)).norm() < 1e-12 * (1.0 + x.norm()));
            let tau = rng.random_range(0.0..5.0);
            let p = ds.rollout_point(&plain, &start, tau);
            let y = Flow::flow(&ds, &x, tau);
            assert!((p.state - y).norm() < 1e-12, "{}", (p.state - y).norm());
            assert!((p.velocity - ds.velocity(&y)).norm() < 1e-12 * (1.0 + p.velocity.norm()));
            let width = ds.time_scale() * rng.random_range(0.001..8.0);
            let (w, reference) = (
                ds.rollout_window(&plain, &p, width),
                ds.window(&p.state, width),
            );
            for (a, b) in [
                (w.radius, reference.radius),
                (w.speed, reference.speed),
                (w.acceleration, reference.acceleration),
            ] {
                if seed == 4 {
                    // Looser past the data, never tighter.
                    assert!(a >= b * (1.0 - 1e-9), "{a} < {b}");
                } else {
                    worst_window = worst_window.max((a - b).abs() / b.abs().max(1e-300));
                }
            }
            assert_window_holds(&ds, &p.state, width, &w, 100, 1e-13, "rollout point");
            let s_ref = ds.sensitivity(&x, tau);
            for origin in [&plain, &with_jacobian] {
                let s = ds.rollout_sensitivity(origin, &p);
                worst_sensitivity =
                    worst_sensitivity.max((s - s_ref).norm() / (1.0 + s_ref.norm()));
            }
            let mut seen = 0;
            ds.sample_rollout(&plain, 0.25, 12, &mut |k, q| {
                let direct = ds.rollout_point(&plain, &start, k as f64 * 0.25);
                assert_eq!(q.time, k as f64 * 0.25);
                assert_eq!(q.state, direct.state);
                assert_eq!(q.velocity, direct.velocity);
                assert_eq!(q.data, direct.data);
                seen += 1;
                std::ops::ControlFlow::Continue(())
            });
            assert_eq!(seen, 12);
        }
    }
    // The same bounds to the rounding of psi(phi_tau x) (the window at the state recomputes the
    // latent point from it) and of the slopes to single precision (rounded up: a relative 6e-8
    // at most), the same sensitivity to rounding.
    assert!(worst_window < 1e-6, "window {worst_window:e}");
    assert!(
        worst_sensitivity < 1e-12,
        "sensitivity {worst_sensitivity:e}"
    );
}

fn unused_point(x: &Vector6<f64>) -> ds_models::RolloutPoint<6> {
    ds_models::RolloutPoint {
        time: 0.0,
        state: *x,
        velocity: Vector6::zeros(),
        data: [0.0; ds_models::ROLLOUT_DATA],
    }
}

/// The rollout's V_L from the latent point equals the certificate's V_L at the state (to
/// rounding), and the future radius holds the whole rest of the rollout: on random points of
/// random weights (including a 12-layer bijection), ||phi_s(y) - y|| at 600 times out to 60
/// time constants stays within it.
#[test]
fn rollout_lyapunov_and_future_radius_hold() {
    let mut rng = SmallRng::seed_from_u64(26);
    let mut deep = random_parameters(610);
    deep.layers.extend(random_parameters(611).layers);
    let mut ratio: f64 = 0.0;
    for seed in 0..5 {
        let ds = LieFlowDs::new(if seed == 4 {
            deep.clone()
        } else {
            random_parameters(600 + seed)
        })
        .unwrap();
        for _ in 0..40 {
            let x = state(&mut rng);
            let origin = ds.rollout_origin(&x, false);
            let tau = rng.random_range(0.0..4.0);
            let p = ds.rollout_point(&origin, &unused_point(&x), tau);
            let level = ds.rollout_lyapunov(&origin, tau, &p.state);
            let reference = ds.certificate().lyapunov(&p.state);
            assert!(
                (level - reference).abs() <= 1e-12 * (1.0 + reference),
                "{level} vs {reference}"
            );
            let radius = ds.rollout_future_radius(&origin, &p);
            assert!(radius.is_finite());
            for k in 0..=600 {
                let s = 60.0 / ds.rate() * (k as f64 / 600.0).powi(3);
                let d = (Flow::flow(&ds, &p.state, s) - p.state).norm();
                assert!(d <= radius * (1.0 + 1e-12) + 1e-13, "{d} > {radius}");
                ratio = ratio.max(d / radius);
            }
        }
    }
    assert!(ratio > 0.05, "the radius is never close: {ratio}");
}

/// The inverse pass pads each layer's features to a multiple of four: layers of 1, 5, 63 and 64
/// features (the most) give the states and velocities of the plain inverse and forward passes.
#[test]
fn rollout_points_agree_at_every_feature_count() {
    let mut rng = SmallRng::seed_from_u64(26);
    let mut parameters = random_parameters(520);
    for (layer, f) in parameters.layers.iter_mut().zip([1usize, 5, 63, 64, 2, 7]) {
        layer.frequencies = (0..3 * f).map(|_| rng.random_range(-2.0..2.0)).collect();
        layer.phases = (0..f).map(|_| rng.random_range(0.0..6.3)).collect();
        layer.weights = (0..3 * f).map(|_| rng.random_range(-0.01..0.01)).collect();
    }
    let ds = LieFlowDs::new(parameters).unwrap();
    for _ in 0..40 {
        let x = state(&mut rng);
        let origin = ds.rollout_origin(&x, false);
        let start = ds.rollout_point(&origin, &unused_point(&x), 0.0);
        let tau = rng.random_range(0.0..5.0);
        let p = ds.rollout_point(&origin, &start, tau);
        let y = Flow::flow(&ds, &x, tau);
        assert!((p.state - y).norm() < 1e-12, "{}", (p.state - y).norm());
        assert!((p.velocity - ds.velocity(&y)).norm() < 1e-12 * (1.0 + p.velocity.norm()));
    }
}

/// Near the attractor the motion is tiny and the rounding of the inverse pass (an absolute
/// error of a few ulps of u0 + Phi(0)) is not small against it: the window bounds' absolute
/// rounding floor keeps them above the sampled motion there, and a NaN width certifies nothing.
#[test]
fn window_bounds_hold_next_to_the_attractor() {
    let mut rng = SmallRng::seed_from_u64(23);
    for seed in 0..4 {
        let parameters = random_parameters(1 + seed);
        let attractor = Vector6::from_iterator(parameters.attractor.iter().copied());
        let ds = LieFlowDs::new(parameters).unwrap();
        for _ in 0..50 {
            let offset = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let y = attractor + offset * 10f64.powf(rng.random_range(-12.0..-8.0));
            let width = ds.time_scale() * 10f64.powf(rng.random_range(-4.0..0.0));
            let w = ds.window(&y, width);
            assert_window_holds(&ds, &y, width, &w, 50, 0.0, "next to the attractor");
        }
        let nan = ds.window(&attractor, f64::NAN);
        assert!(nan.radius.is_nan() && nan.speed.is_nan() && nan.acceleration.is_nan());
    }
}

/// The committed CLFD skill weights (`fixtures/models/lieflow_<skill>.json`), whose bounds are
/// far looser than the random weights' (L_inv 36 to 81).
fn trained(skill: &str) -> LieFlowDs {
    let path = format!(
        "{}/../../fixtures/models/lieflow_{skill}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    LieFlowDs::new(serde_json::from_value(file["lieflow"].clone()).unwrap()).unwrap()
}

/// The window bounds on the trained weights (docs/math.md, "Path bounds"): at rollout points of
/// chart states up to 40 cm and 1 rad from the goal, over widths from 0.002 to 4 time scales,
/// the radius, speed and acceleration hold at 200 points of each window; at the shortest widths
/// the speed bound is within 25% of the speed at the window's start (the path bounds are exact
/// at zero width), where the ball bounds alone were up to 20 times it.
#[test]
fn window_bounds_hold_on_the_trained_skills() {
    let mut rng = SmallRng::seed_from_u64(27);
    for skill in ["pouring", "bottle2shelf", "platestandingtolying", "openbox"] {
        let ds = trained(skill);
        let mut worst_short_speed = f64::INFINITY;
        for _ in 0..40 {
            let x = Vector6::from_fn(|k, _| {
                if k < 3 {
                    rng.random_range(-0.4..0.4)
                } else {
                    rng.random_range(-1.0..1.0)
                }
            });
            let origin = ds.rollout_origin(&x, false);
            let start = ds.rollout_point(&origin, &unused_point(&x), 0.0);
            let p = ds.rollout_point(&origin, &start, rng.random_range(0.0..10.0));
            let short = rng.random_bool(0.5);
            let width = ds.time_scale()
                * if short {
                    rng.random_range(0.002..0.01)
                } else {
                    rng.random_range(0.01..4.0)
                };
            let w = ds.rollout_window(&origin, &p, width);
            // The plain window at the state agrees (to the rounding of psi(phi_tau x) and of
            // the kept norms to single precision).
            let plain = ds.window(&p.state, width);
            for (a, b) in [
                (w.radius, plain.radius),
                (w.speed, plain.speed),
                (w.acceleration, plain.acceleration),
            ] {
                assert!((a - b).abs() <= 1e-6 * b.abs(), "{skill}: {a} vs {b}");
            }
            assert_window_holds(&ds, &p.state, width, &w, 200, 1e-13, skill);
            if short && p.velocity.norm() > 1e-3 {
                worst_short_speed = worst_short_speed.min(p.velocity.norm() / w.speed);
            }
        }
        assert!(
            worst_short_speed.is_finite() && worst_short_speed > 0.8,
            "{skill}: the speed bound is {} times the speed at short widths",
            1.0 / worst_short_speed
        );
    }
}
