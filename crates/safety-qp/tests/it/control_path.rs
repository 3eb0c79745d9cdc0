//! The control path in any dimension: every `ValueFunction::evaluate` and every filter tick
//! allocates nothing (counted, on ordinary and long-horizon states); the filters keep their
//! barrier inequalities in 3-D; modulation works in 10-D (no obstacle skipped); and NaN injected
//! into f, h, grad h, V or grad V is a typed error at every filter, never a `Passthrough` or
//! `Corrected` tick (docs/math.md, "Non-finite values").

use crate::alloc::allocations;
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{
    DynamicalSystem, LinearDs, SpiralDs, SpiralSettings, StabilityCertificate, StableNode,
    StableNodeParameters,
};
use geometry::{Ball, Curvature, ModulationGeometry, SafetyFunction, SafetyValue};
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};
use proptest::prelude::*;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, LearnedValue, RolloutSettings, RolloutValue,
    SoftminSettings, SoftminValue, ValueFunction, ValueSample,
};
use safety_qp::{
    BarrierFilter, BarrierSettings, CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, Error,
    FilterOutcome, FilterStatus, InfeasiblePolicy, LastLayerFilter, LastLayerSettings,
    LyapunovSlackFilter, LyapunovSlackSettings, ModulationFilter, ModulationSettings, Nominal,
    SafetyFilter, StackedFilter, StackedSettings, TailEffect,
};

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn stacked_settings() -> StackedSettings {
    StackedSettings::default()
        .with_value_gain(1.0)
        .with_safety_gain(2.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}
fn cbf_v_settings() -> CbfOnVSettings {
    CbfOnVSettings::default()
        .with_value_gain(1.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}
fn cbf_h_settings() -> CbfOnHSettings {
    CbfOnHSettings::default().with_safety_gain(1.0)
}
fn slack_settings() -> LyapunovSlackSettings {
    LyapunovSlackSettings::default()
        .with_value_gain(1.0)
        .with_lyapunov_gain(0.5)
        .with_slack_weight(10.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}

fn spiral(decay_rate: f64) -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(decay_rate)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

/// A 3-D linear DS: a skewed rotation about an axis with decay along it.
fn linear_3d() -> LinearDs<3> {
    let block = Matrix3::new(-0.4, 1.5, 0.0, -1.5, -0.4, 0.0, 0.0, 0.0, -0.8);
    let basis = Matrix3::new(1.0, 0.3, -0.2, 0.1, 1.0, 0.25, -0.15, 0.2, 1.0);
    LinearDs::new(
        basis * block * basis.try_inverse().unwrap(),
        Vector3::zeros(),
    )
    .unwrap()
}

fn circle_states(n: usize, radius: f64) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            Vector2::new(radius * a.cos(), radius * a.sin())
        })
        .collect()
}

fn sphere_states(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = SmallRng::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector3::from_fn(|_, _| rng.random_range(-2.5..2.5)))
        .filter(|x: &Vector3<f64>| (x - Vector3::new(1.0, -0.5, 0.4)).norm() > 0.8)
        .collect()
}

/// Evaluates every state once before counting (lazy one-time set-up must not count), then
/// counts the allocations of a second pass.
fn count<X>(states: &[X], mut f: impl FnMut(&X)) -> usize {
    for x in states {
        f(x);
    }
    allocations(|| {
        for x in states {
            f(x);
        }
    })
    .1
}

#[test]
fn every_value_function_and_filter_tick_allocates_nothing() {
    let ball = Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap();
    let small_ball = Ball::new(Vector2::new(0.0, -1.0), 0.15).unwrap();
    let ordinary = spiral(0.5);
    let slow = spiral(0.05); // horizons past 100 s: long scans, refinement, early stops
    let xs = circle_states(32, 2.5);
    let closed = ClosedFormValue::new(&ordinary, ball, ClosedFormSettings::default()).unwrap();
    let closed_long =
        ClosedFormValue::new(&slow, small_ball, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(&ordinary, ball, RolloutSettings::default()).unwrap();
    let rollout_long = RolloutValue::new(&slow, small_ball, RolloutSettings::default()).unwrap();
    let softmin = SoftminValue::new(
        &ordinary,
        ball,
        SoftminSettings::default()
            .with_horizon(Default::default())
            .with_samples(200)
            .with_sharpness(40.0),
    )
    .unwrap();
    let values: [(&str, &dyn ValueFunction<2>); 5] = [
        ("closed form", &closed),
        ("closed form, 100 s horizon", &closed_long),
        ("rollout", &rollout),
        ("rollout, 100 s horizon", &rollout_long),
        ("softmin", &softmin),
    ];
    for (name, v) in values {
        assert_eq!(
            count(&xs, |x| {
                std::hint::black_box(v.evaluate(x).unwrap());
            }),
            0,
            "{name}"
        );
    }
    let node = StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap();
    let learned = LearnedValue::new(
        ValueNetwork::new(fixture::<ValueNetworkParameters>("value_jshape.json")).unwrap(),
    );
    let node_xs: Vec<_> = circle_states(32, 0.03)
        .into_iter()
        .map(|x| x + node.attractor())
        .collect();
    assert_eq!(
        count(&node_xs, |x| {
            std::hint::black_box(learned.evaluate(x).unwrap());
        }),
        0,
        "learned value"
    );

    // Every filter, over the closed-form V (2-D) and 3-D.
    let nominal = Nominal::new(&ordinary, ball);
    let cbf_v = CbfOnV::new(&ordinary, &closed, ball, cbf_v_settings()).unwrap();
    let cbf_h = CbfOnH::new(&ordinary, ball, cbf_h_settings()).unwrap();
    let stacked = StackedFilter::new(&ordinary, &closed, ball, stacked_settings()).unwrap();
    let stacked_rollout =
        StackedFilter::new(&ordinary, &rollout, ball, stacked_settings()).unwrap();
    let slack = LyapunovSlackFilter::new(&ordinary, &closed, ball, slack_settings()).unwrap();
    let modulation = ModulationFilter::new(
        &ordinary,
        vec![ball, Ball::new(Vector2::new(1.5, 1.0), 0.2).unwrap()],
        ModulationSettings::default().with_tail_effect(TailEffect::Removed),
    )
    .unwrap();
    let second = Ball::new(Vector2::new(1.6, 0.8), 0.3).unwrap();
    let third = Ball::new(Vector2::new(-1.5, 1.2), 0.4).unwrap();
    let more: Vec<_> = [second, third]
        .iter()
        .map(|b| ClosedFormValue::new(&ordinary, *b, ClosedFormSettings::default()).unwrap())
        .collect();
    let barrier = BarrierFilter::new(vec![&closed], BarrierSettings::default()).unwrap();
    let barrier3 = BarrierFilter::new(
        vec![&closed, &more[0], &more[1]],
        BarrierSettings::default(),
    )
    .unwrap();
    let barrier_rollout = BarrierFilter::new(vec![&rollout], BarrierSettings::default()).unwrap();
    let barrier_shared = BarrierFilter::new(
        reach_value::RolloutValues::new(
            &ordinary,
            vec![ball, second, third],
            RolloutSettings::default(),
        )
        .unwrap(),
        BarrierSettings::default(),
    )
    .unwrap();
    let uncapped = ClosedFormSettings::default().with_cap(reach_value::HorizonCap::Off);
    let predicted = reach_value::MovingObstacle::new(
        ClosedFormValue::new(&ordinary, ball, uncapped).unwrap(),
        Vector2::new(0.3, -0.2),
    )
    .unwrap();
    let barrier_moving = BarrierFilter::new(vec![&predicted], BarrierSettings::default()).unwrap();
    let filters: [(&str, &dyn SafetyFilter<2>); 12] = [
        (
            "barrier filter over a moving obstacle's predicted V",
            &barrier_moving,
        ),
        (
            "barrier filter over one shared rollout, three obstacles",
            &barrier_shared,
        ),
        ("barrier filter, one obstacle", &barrier),
        ("barrier filter, three obstacles", &barrier3),
        ("barrier filter over a rollout V", &barrier_rollout),
        ("nominal", &nominal),
        ("CBF on V", &cbf_v),
        ("CBF on h", &cbf_h),
        ("stacked", &stacked),
        ("stacked over a rollout V", &stacked_rollout),
        ("Lyapunov slack", &slack),
        ("modulation", &modulation),
    ];
    for (name, f) in filters {
        assert_eq!(
            count(&xs, |x| {
                std::hint::black_box(f.filter(x).unwrap());
            }),
            0,
            "{name}"
        );
    }
    // The barrier filters' ticks above include recovery ticks (the default escape: V < 0) and
    // passthrough ones.
    barrier3.reset();
    let values: Vec<f64> = xs
        .iter()
        .map(|x| barrier3.filter(x).unwrap().value.unwrap())
        .collect();
    assert!(values.iter().any(|v| *v < 0.0) && values.iter().any(|v| *v >= 0.0));
    let node_ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let last_layer = LastLayerFilter::new(
        &node,
        &learned,
        node_ball,
        LastLayerSettings::default()
            .with_value_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    assert_eq!(
        count(&node_xs, |x| {
            std::hint::black_box(last_layer.filter(x).unwrap());
        }),
        0,
        "last layer"
    );

    let ds3 = linear_3d();
    let ball3 = Ball::new(Vector3::new(1.0, -0.5, 0.4), 0.5).unwrap();
    let closed3 = ClosedFormValue::new(&ds3, ball3, ClosedFormSettings::default()).unwrap();
    let rollout3 = RolloutValue::new(&ds3, ball3, RolloutSettings::default()).unwrap();
    let stacked3 = StackedFilter::new(&ds3, &closed3, ball3, stacked_settings()).unwrap();
    let modulation3 = ModulationFilter::new(
        &ds3,
        vec![ball3],
        ModulationSettings::default().with_tail_effect(TailEffect::Present),
    )
    .unwrap();
    let xs3 = sphere_states(64, 5);
    assert_eq!(
        count(&xs3, |x| {
            std::hint::black_box(closed3.evaluate(x).unwrap());
        }),
        0
    );
    assert_eq!(
        count(&xs3, |x| {
            std::hint::black_box(rollout3.evaluate(x).unwrap());
        }),
        0
    );
    assert_eq!(
        count(&xs3, |x| {
            std::hint::black_box(stacked3.filter(x).unwrap());
        }),
        0
    );
    assert_eq!(
        count(&xs3, |x| {
            std::hint::black_box(modulation3.filter(x).unwrap());
        }),
        0
    );
}

/// grad b . command + a b >= -tolerance for the row (V or h) of a tick.
fn holds(value: f64, gradient: &SVector<f64, 3>, command: &SVector<f64, 3>, gain: f64) -> bool {
    gradient.dot(command) + gain * value >= -1e-9 * (1.0 + gradient.norm() * command.norm())
}

#[test]
fn the_filters_keep_their_barriers_in_3d() {
    let ds = linear_3d();
    let ball = Ball::new(Vector3::new(1.0, -0.5, 0.4), 0.8).unwrap();
    let closed = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(&ds, ball, RolloutSettings::default()).unwrap();
    let cbf_v = CbfOnV::new(&ds, &closed, ball, cbf_v_settings()).unwrap();
    let cbf_h = CbfOnH::new(&ds, ball, cbf_h_settings()).unwrap();
    let stacked = StackedFilter::new(&ds, &rollout, ball, stacked_settings()).unwrap();
    let slack = LyapunovSlackFilter::new(&ds, &closed, ball, slack_settings()).unwrap();
    let (mut unsafe_states, mut passthrough, mut corrected) = (0, 0, 0);
    for x in sphere_states(600, 17) {
        let v = closed.evaluate(&x).unwrap();
        let r = rollout.evaluate(&x).unwrap();
        assert!(
            (v.value - r.value).abs() < 1e-6,
            "{} vs {}",
            v.value,
            r.value
        );
        assert!((v.gradient - r.gradient).norm() < 1e-4 * (1.0 + v.gradient.norm()));
        let h = ball.evaluate(&x);
        let f = ds.velocity(&x);
        unsafe_states += usize::from(v.value < 0.0);

        let tick = cbf_v.filter(&x).unwrap();
        assert!(holds(
            v.value,
            &v.gradient,
            &tick.command,
            cbf_v_settings().value_gain
        ));
        // Nominally safe with the row already satisfied: unchanged, bit for bit.
        if v.gradient.dot(&f) + v.value >= 0.0 {
            assert_eq!(tick.status, FilterStatus::Passthrough);
            assert_eq!(tick.command, f);
            passthrough += 1;
        } else {
            assert_eq!(tick.status, FilterStatus::Corrected);
            corrected += 1;
        }
        let tick = cbf_h.filter(&x).unwrap();
        assert!(holds(
            h.value,
            &h.gradient,
            &tick.command,
            cbf_h_settings().safety_gain
        ));

        let tick = stacked.filter(&x).unwrap();
        match tick.status {
            FilterStatus::Passthrough | FilterStatus::Corrected => {
                assert!(holds(
                    h.value,
                    &h.gradient,
                    &tick.command,
                    stacked_settings().safety_gain
                ));
                assert!(holds(
                    r.value,
                    &r.gradient,
                    &tick.command,
                    stacked_settings().value_gain
                ));
            }
            // The priority fallback keeps the h row.
            FilterStatus::Infeasible { .. } => {
                assert!(holds(
                    h.value,
                    &h.gradient,
                    &tick.command,
                    stacked_settings().safety_gain
                ))
            }
        }
        let tick = slack.filter(&x).unwrap();
        assert!(holds(
            v.value,
            &v.gradient,
            &tick.command,
            slack_settings().value_gain
        ));
        assert!(tick.slack >= -1e-12);
    }
    assert!(
        unsafe_states > 50 && passthrough > 100 && corrected > 50,
        "{unsafe_states} unsafe, {passthrough} passthrough, {corrected} corrected"
    );
}

#[test]
fn modulation_reshapes_the_flow_in_any_dimension() {
    // In 10-D (the old fixed tangent basis skipped every obstacle for N > 8): near the ball the
    // normal component towards the obstacle is compressed by 1 - 1/Gamma, the tangential ones
    // stretched by 1 + 1/Gamma, and the boundary is never crossed inward.
    const N: usize = 10;
    let a = -SMatrix::<f64, N, N>::identity();
    let certificate =
        StabilityCertificate::for_linear(&a, SVector::zeros(), &SMatrix::identity()).unwrap();
    let ds = LinearDs::with_certificate(a, SVector::zeros(), certificate).unwrap();
    let mut centre = SVector::<f64, N>::zeros();
    centre[0] = 2.0;
    let ball = Ball::new(centre, 0.5).unwrap();
    let filter = ModulationFilter::new(
        &ds,
        vec![ball],
        ModulationSettings::default().with_tail_effect(TailEffect::Present),
    )
    .unwrap();
    let mut rng = SmallRng::seed_from_u64(10);
    for _ in 0..200 {
        let mut x = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-0.3..0.3));
        x[0] += 2.0 + rng.random_range(0.55..1.5);
        let tick = filter.filter(&x).unwrap();
        let gamma = ball.gamma(&x);
        let n = ball.normal(&x);
        let f = ds.velocity(&x);
        assert_eq!(tick.status, FilterStatus::Corrected);
        // Radial (reference = normal for a ball): compressed; tangential: stretched.
        let radial = tick.command.dot(&n);
        assert!((radial - (1.0 - 1.0 / gamma) * f.dot(&n)).abs() < 1e-9 * (1.0 + f.norm()));
        let tangential = tick.command - radial * n;
        let f_tangential = f - f.dot(&n) * n;
        assert!((tangential - (1.0 + 1.0 / gamma) * f_tangential).norm() < 1e-9 * (1.0 + f.norm()));
    }
}

/// A safety function (a ball's) or a value function that answers NaN where `normal . x > offset`.
#[derive(Clone, Copy, Debug)]
struct Fault {
    normal: Vector2<f64>,
    offset: f64,
    /// Which number turns NaN: 0 value, 1 gradient.
    part: u8,
}

impl Fault {
    fn hit(&self, x: &Vector2<f64>) -> bool {
        self.normal.dot(x) > self.offset
    }
}

struct FaultyH {
    ball: Ball<2>,
    fault: Fault,
}

impl SafetyFunction<2> for FaultyH {
    fn evaluate(&self, x: &Vector2<f64>) -> SafetyValue<2> {
        let mut s = self.ball.evaluate(x);
        if self.fault.hit(x) {
            if self.fault.part == 0 {
                s.value = f64::NAN;
            } else {
                s.gradient.y = f64::NAN;
            }
        }
        s
    }
    fn lower_bound_on_ball(&self, c: &Vector2<f64>, r: f64) -> f64 {
        self.ball.lower_bound_on_ball(c, r)
    }
    fn curvature_on_ball(&self, c: &Vector2<f64>, r: f64) -> Option<Curvature> {
        self.ball.curvature_on_ball(c, r)
    }
}

impl ModulationGeometry<2> for FaultyH {
    fn gamma(&self, x: &Vector2<f64>) -> f64 {
        if self.fault.hit(x) {
            f64::NAN
        } else {
            self.ball.gamma(x)
        }
    }
    fn normal(&self, x: &Vector2<f64>) -> Vector2<f64> {
        self.ball.normal(x)
    }
    fn reference_point(&self) -> Vector2<f64> {
        self.ball.reference_point()
    }
    fn reference_direction(&self, x: &Vector2<f64>) -> Vector2<f64> {
        self.ball.reference_direction(x)
    }
}

struct FaultyV<'a> {
    inner: &'a dyn ValueFunction<2>,
    fault: Fault,
}

impl ValueFunction<2> for FaultyV<'_> {
    fn evaluate(&self, x: &Vector2<f64>) -> Result<ValueSample<2>, reach_value::Error> {
        let mut s = self.inner.evaluate(x)?;
        if self.fault.hit(x) {
            if self.fault.part == 0 {
                s.value = f64::NAN;
            } else {
                s.gradient.x = f64::NAN;
            }
        }
        Ok(s)
    }
}

/// A DS (the spiral's) whose velocity is NaN where the fault hits.
struct FaultyF {
    ds: SpiralDs,
    fault: Fault,
}

impl DynamicalSystem<2> for FaultyF {
    fn velocity(&self, x: &Vector2<f64>) -> Vector2<f64> {
        if self.fault.hit(x) {
            Vector2::new(f64::NAN, 0.0)
        } else {
            self.ds.velocity(x)
        }
    }
    fn jacobian(&self, x: &Vector2<f64>) -> SMatrix<f64, 2, 2> {
        self.ds.jacobian(x)
    }
    fn attractor(&self) -> &Vector2<f64> {
        self.ds.attractor()
    }
    fn certificate(&self) -> &StabilityCertificate<2> {
        self.ds.certificate()
    }
}

/// A tick follows the rule: an error, or finite numbers with any status.
fn finite_tick(r: &Result<FilterOutcome<2>, Error>) -> bool {
    match r {
        Err(_) => true,
        Ok(t) => {
            t.command.iter().all(|c| c.is_finite())
                && t.correction.iter().all(|c| c.is_finite())
                && t.safety.is_finite()
                && t.value.is_none_or(f64::is_finite)
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn nan_in_any_input_is_an_error_at_every_filter(
        nx in -1.0..1.0f64,
        ny in -1.0..1.0f64,
        offset in -3.0..3.0f64,
        part in 0u8..2,
        target in 0u8..3,
        a in -2.5..2.5f64,
        b in -2.5..2.5f64,
    ) {
        let x = Vector2::new(a, b);
        let fault = Fault { normal: Vector2::new(nx, ny), offset, part };
        let ball = Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap();
        let ds = spiral(0.5);
        let closed = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
        let faulty_h = FaultyH { ball, fault };
        let faulty_v = FaultyV { inner: &closed, fault };
        let faulty_f = FaultyF { ds: ds.clone(), fault };
        let hit = fault.hit(&x);
        let mut results: Vec<(&str, Result<FilterOutcome<2>, Error>)> = Vec::new();
        match target {
            // NaN in h or grad h (and in Gamma for modulation).
            0 => {
                results.push(("stacked", StackedFilter::new(&ds, &closed, &faulty_h, stacked_settings()).unwrap().filter(&x)));
                results.push(("CBF on h", CbfOnH::new(&ds, &faulty_h, cbf_h_settings()).unwrap().filter(&x)));
                results.push(("modulation", ModulationFilter::new(&ds, vec![&faulty_h], ModulationSettings::default().with_tail_effect(TailEffect::Present)).unwrap().filter(&x)));
            }
            // NaN in V or grad V.
            1 => {
                results.push(("stacked", StackedFilter::new(&ds, &faulty_v, ball, stacked_settings()).unwrap().filter(&x)));
                results.push(("CBF on V", CbfOnV::new(&ds, &faulty_v, ball, cbf_v_settings()).unwrap().filter(&x)));
                results.push(("slack", LyapunovSlackFilter::new(&ds, &faulty_v, ball, slack_settings()).unwrap().filter(&x)));
            }
            // NaN in f.
            _ => {
                results.push(("nominal", Nominal::new(&faulty_f, ball).filter(&x)));
                results.push(("stacked", StackedFilter::new(&faulty_f, &closed, ball, stacked_settings()).unwrap().filter(&x)));
                results.push(("CBF on V", CbfOnV::new(&faulty_f, &closed, ball, cbf_v_settings()).unwrap().filter(&x)));
                results.push(("CBF on h", CbfOnH::new(&faulty_f, ball, cbf_h_settings()).unwrap().filter(&x)));
                results.push(("slack", LyapunovSlackFilter::new(&faulty_f, &closed, ball, slack_settings()).unwrap().filter(&x)));
                results.push(("modulation", ModulationFilter::new(&faulty_f, vec![ball], ModulationSettings::default().with_tail_effect(TailEffect::Removed)).unwrap().filter(&x)));
            }
        }
        for (name, r) in &results {
            prop_assert!(finite_tick(r), "{}: {:?}", name, r);
            // Where the NaN is read by the tick, the tick is a typed error.
            if hit {
                prop_assert!(matches!(r, Err(Error::NotFinite { .. })), "{}: {:?}", name, r);
            }
        }
    }
}

/// The SE(3) certificate on the goal chart (issue 14): the LieFlow DS's closed-form and softmin
/// values through `ChartSafety`, and a `BarrierFilter` tick at N = 6, allocate nothing.
#[test]
fn se3_certificate_allocates_nothing() {
    use ds_models::lieflow::{LieCouplingParameters, LieFlowDs, LieFlowParameters};
    use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};
    use reach_value::ChartSafety;
    let mut rng = SmallRng::seed_from_u64(61);
    let layers = (0..4)
        .map(|_| {
            let q = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0))
                .qr()
                .q();
            LieCouplingParameters {
                mixing: (0..36).map(|k| q[(k / 6, k % 6)]).collect(),
                frequencies: (0..24).map(|_| rng.random_range(-2.0..2.0)).collect(),
                phases: (0..8)
                    .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                    .collect(),
                weights: (0..24).map(|_| rng.random_range(-0.01..0.01)).collect(),
                linear: (0..9).map(|_| rng.random_range(-0.05..0.05)).collect(),
            }
        })
        .collect();
    let ds = LieFlowDs::new(LieFlowParameters {
        attractor: vec![0.0; 6],
        scales: vec![0.2, 0.2, 0.2, 1.5, 1.5, 1.5],
        layers,
        rate: 1.0,
    })
    .unwrap();
    let goal = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.3),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let start = Vector6::new(0.3, 0.2, -0.1, 0.8, -0.5, 0.3);
    let chart = ChartSafety::new(
        goal,
        Ball::new(Vector3::new(0.75, 0.1, 0.35), 0.05).unwrap(),
    )
    .unwrap();
    let closed = ClosedFormValue::new(&ds, &chart, ClosedFormSettings::default()).unwrap();
    let softmin =
        SoftminValue::new(&ds, &chart, SoftminSettings::default().with_samples(50)).unwrap();
    let filter = BarrierFilter::new(
        vec![ClosedFormValue::new(&ds, &chart, ClosedFormSettings::default()).unwrap()],
        BarrierSettings::default(),
    )
    .unwrap();
    let xs: Vec<Vector6<f64>> = (0..8)
        .map(|_| start + Vector6::from_fn(|_, _| rng.random_range(-0.2..0.2)))
        .collect();
    assert_eq!(
        count(&xs, |x| {
            let _ = closed.evaluate(x).unwrap();
        }),
        0
    );
    assert_eq!(
        count(&xs, |x| {
            let _ = softmin.evaluate(x).unwrap();
        }),
        0
    );
    assert_eq!(
        count(&xs, |x| {
            let _ = filter.filter(x).unwrap();
        }),
        0
    );
}
