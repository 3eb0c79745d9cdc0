//! Bad input never panics, hangs or reads as safe (issues "sound certificate" and "bad input"):
//! each case found is kept here, and property tests throw random finite, huge, tiny, NaN and
//! infinite states and faulty safety functions at every value function. The rule
//! (docs/math.md, "Non-finite values"): a typed error, or a finite value and gradient; a state
//! that cannot be certified is an error, never safe.

use crate::common::{reference_minimum, V2};
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{
    DynamicalSystem, LinearDs, LpvDs, LpvDsParameters, SpiralDs, SpiralSettings, StableNode,
    StableNodeParameters,
};
use geometry::{Ball, Curvature, SafetyFunction, SafetyValue};
use nalgebra::{Matrix2, SVector, Vector2};
use proptest::prelude::*;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Error, LearnedValue, MinimiserKind, RolloutSettings,
    RolloutValue, SoftminSettings, SoftminValue, ValueFunction, ValueSample, MAX_GRID_INTERVALS,
    MAX_REFINEMENTS, MAX_SAMPLES_PER_STEP, MAX_SOFTMIN_SAMPLES, MAX_STEPS,
};

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn minus_identity() -> LinearDs<2> {
    LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap()
}

fn spiral() -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(V2::zeros()),
    )
    .unwrap()
}

fn head_on_ball() -> Ball<2> {
    Ball::new(V2::new(2.0, 0.0), 0.5).unwrap()
}

/// A safety function that is a ball's but answers NaN (value, gradient or both) in a half-plane.
#[derive(Clone, Copy, Debug)]
struct Faulty {
    ball: Ball<2>,
    /// NaN where normal . x > offset.
    normal: V2,
    offset: f64,
    /// 0: NaN value, 1: NaN gradient, 2: +infinity value.
    mode: u8,
}

impl SafetyFunction<2> for Faulty {
    fn evaluate(&self, x: &V2) -> SafetyValue<2> {
        let mut s = self.ball.evaluate(x);
        if self.normal.dot(x) > self.offset {
            match self.mode {
                0 => s.value = f64::NAN,
                1 => s.gradient.x = f64::NAN,
                _ => s.value = f64::INFINITY,
            }
        }
        s
    }
    fn lower_bound_on_ball(&self, centre: &V2, radius: f64) -> f64 {
        self.ball.lower_bound_on_ball(centre, radius)
    }
    fn curvature_on_ball(&self, centre: &V2, radius: f64) -> Option<Curvature> {
        self.ball.curvature_on_ball(centre, radius)
    }
}

/// A ball that offers no bound the search could use away from the attractor: no curvature
/// bound anywhere and a NaN ball bound beyond 0.5 from the origin.
#[derive(Clone, Copy, Debug)]
struct Unbounded(Ball<2>);

impl SafetyFunction<2> for Unbounded {
    fn evaluate(&self, x: &V2) -> SafetyValue<2> {
        self.0.evaluate(x)
    }
    fn lower_bound_on_ball(&self, centre: &V2, radius: f64) -> f64 {
        if centre.norm() > 0.5 {
            f64::NAN
        } else {
            self.0.lower_bound_on_ball(centre, radius)
        }
    }
}

/// A valid result is finite everywhere it is read (a learned value has no horizon: NaN, as
/// documented).
fn finite<const N: usize>(s: &ValueSample<N>) -> bool {
    s.value.is_finite()
        && s.gradient.iter().all(|g| g.is_finite())
        && (s.horizon.is_finite() || s.minimiser.kind == MinimiserKind::Learned)
}

/// The rule: an error, or a finite sample.
fn follows_the_rule<const N: usize>(r: &Result<ValueSample<N>, Error>) -> bool {
    match r {
        Ok(s) => finite(s),
        Err(_) => true,
    }
}

#[test]
fn every_reproduced_case_now_holds() {
    // grid_intervals = usize::MAX used to wrap n + 1 to 0 and return the cap (+1.49) inside the
    // ball; every count setting has a checked range now.
    let huge_grid = ClosedFormSettings::default().with_grid_intervals(usize::MAX);
    assert!(matches!(
        ClosedFormValue::new(minus_identity(), head_on_ball(), huge_grid),
        Err(Error::OutOfRange {
            what: "grid_intervals",
            max: MAX_GRID_INTERVALS,
            ..
        })
    ));
    let huge_budget = ClosedFormSettings::default().with_max_refinements(MAX_REFINEMENTS + 1);
    assert!(ClosedFormValue::new(minus_identity(), head_on_ball(), huge_budget).is_err());
    for (what, settings) in [
        (
            "samples_per_step",
            RolloutSettings::default().with_samples_per_step(MAX_SAMPLES_PER_STEP + 1),
        ),
        (
            "max_steps",
            RolloutSettings::default().with_max_steps(MAX_STEPS + 1),
        ),
        (
            "max_refinements",
            RolloutSettings::default().with_max_refinements(usize::MAX),
        ),
    ] {
        assert!(
            matches!(
                RolloutValue::new(minus_identity(), head_on_ball(), settings),
                Err(Error::OutOfRange { what: w, .. }) if w == what
            ),
            "{what}"
        );
    }
    let many_samples = SoftminSettings::default()
        .with_horizon(Default::default())
        .with_samples(MAX_SOFTMIN_SAMPLES + 1)
        .with_sharpness(10.0);
    assert!(matches!(
        SoftminValue::new(spiral(), head_on_ball(), many_samples),
        Err(Error::OutOfRange {
            what: "samples",
            ..
        })
    ));

    // Where V_L(x) overflows, T was infinite and V the cap ("safe"); the true V is -0.5.
    let ro =
        RolloutValue::new(minus_identity(), head_on_ball(), RolloutSettings::default()).unwrap();
    let cf = ClosedFormValue::new(
        minus_identity(),
        head_on_ball(),
        ClosedFormSettings::default(),
    )
    .unwrap();
    let soft = SoftminValue::new(
        minus_identity(),
        head_on_ball(),
        SoftminSettings::default()
            .with_horizon(Default::default())
            .with_samples(100)
            .with_sharpness(50.0),
    )
    .unwrap();
    for x in [
        V2::new(1e200, 0.0),
        V2::new(1e300, 0.0),
        V2::new(-1e160, 1e160),
    ] {
        assert!(
            matches!(ro.evaluate(&x), Err(Error::NotFinite { .. })),
            "{x:?}"
        );
        assert!(
            matches!(cf.evaluate(&x), Err(Error::NotFinite { .. })),
            "{x:?}"
        );
        assert!(
            matches!(soft.evaluate(&x), Err(Error::NotFinite { .. })),
            "{x:?}"
        );
    }
    // Far but certifiable: the head-on rollout from (1e100, 0) runs through the ball.
    let far = cf.evaluate(&V2::new(1e100, 0.0)).unwrap();
    assert!((far.value + 0.5).abs() < 1e-9, "{far:?}");

    // The LPV-DS fixture at 1e155 and the Neural ODE at 1e300: typed errors, not the cap.
    let lpv = LpvDs::new(fixture::<LpvDsParameters<2>>("lpvds_jshape.json")).unwrap();
    let lpv_ball = Ball::new(lpv.attractor() + V2::new(0.0, 0.05), 0.01).unwrap();
    let lpv_value = RolloutValue::new(&lpv, lpv_ball, RolloutSettings::default()).unwrap();
    assert!(matches!(
        lpv_value.evaluate(&V2::new(1e155, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    // ... while the LPV-DS velocity stays defined far away (the dominant component).
    assert!(lpv
        .velocity(&V2::new(1e155, 0.0))
        .iter()
        .all(|v| v.is_finite()));
    let node = StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap();
    let node_ball = Ball::new(V2::new(0.009, -0.0195), 0.0025).unwrap();
    let node_value = RolloutValue::new(
        &node,
        node_ball,
        RolloutSettings::default().with_horizon(reach_value::Horizon::default().with_eta(1e-3)),
    )
    .unwrap();
    assert!(matches!(
        node_value.evaluate(&V2::new(1e300, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    // The learned value network is finite far away (tanh saturates) or an error; never NaN.
    let network =
        ValueNetwork::<2>::new(fixture::<ValueNetworkParameters>("value_jshape.json")).unwrap();
    let learned = LearnedValue::new(network);
    for x in [V2::new(1e300, 0.0), V2::new(f64::MAX, -f64::MAX)] {
        assert!(follows_the_rule(&learned.evaluate(&x)), "{x:?}");
    }

    // NaN or infinite h, grad h along the rollout: an error, never "no candidate, capped".
    for mode in 0..3 {
        let faulty = Faulty {
            ball: head_on_ball(),
            normal: V2::new(-1.0, 0.0),
            offset: -3.0, // x < 3: the rollout from (4, 0) reaches it
            mode,
        };
        let x = V2::new(4.0, 0.0);
        let cf = ClosedFormValue::new(minus_identity(), faulty, ClosedFormSettings::default());
        let ro = RolloutValue::new(minus_identity(), faulty, RolloutSettings::default());
        let soft = SoftminValue::new(
            minus_identity(),
            faulty,
            SoftminSettings::default()
                .with_horizon(Default::default())
                .with_samples(50)
                .with_sharpness(50.0),
        );
        for r in [
            cf.unwrap().evaluate(&x),
            ro.unwrap().evaluate(&x),
            soft.unwrap().evaluate(&x),
        ] {
            assert!(
                matches!(r, Err(Error::NotFinite { .. })),
                "mode {mode}: {r:?}"
            );
        }
    }
}

#[test]
fn a_search_without_any_bound_is_an_error_not_a_value() {
    // Nothing certifies an interval: the search refines to its limits, finds no lower bound and
    // answers an error rather than the (attained, maybe too high) best value.
    let shape = Unbounded(Ball::new(V2::new(0.0, -1.0), 0.3).unwrap());
    for settings in [
        ClosedFormSettings::default(),
        ClosedFormSettings::default().with_max_refinements(0),
    ] {
        let cf = ClosedFormValue::new(spiral(), shape, settings).unwrap();
        let r = cf.evaluate(&V2::new(2.5, 0.0));
        assert!(matches!(r, Err(Error::NotFinite { .. })), "{r:?}");
    }
    let ro = RolloutValue::new(spiral(), shape, RolloutSettings::default()).unwrap();
    let r = ro.evaluate(&V2::new(2.5, 0.0));
    assert!(matches!(r, Err(Error::NotFinite { .. })), "{r:?}");
}

#[test]
fn an_exhausted_search_errs_on_the_unsafe_side_and_says_so() {
    // The long-horizon case of the issue (sigma = 0.05, omega = 2, a 15 cm ball) with no
    // refinement budget and the fewest grid intervals: V is then a certified lower bound.
    let slow = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.05)
            .with_angular_rate(2.0)
            .with_attractor(V2::zeros()),
    )
    .unwrap();
    let ball = Ball::new(V2::new(0.0, -1.0), 0.15).unwrap();
    let starved = ClosedFormValue::new(
        &slow,
        ball,
        ClosedFormSettings::default().with_max_refinements(0),
    )
    .unwrap();
    let full = ClosedFormValue::new(&slow, ball, ClosedFormSettings::default()).unwrap();
    let mut bounded = 0;
    for k in 0..16 {
        let a = k as f64 * std::f64::consts::TAU / 16.0;
        let x = V2::new(2.5 * a.cos(), 2.5 * a.sin());
        let (s, v) = (starved.evaluate(&x).unwrap(), full.evaluate(&x).unwrap());
        assert!(
            s.value <= v.value + 1e-12,
            "starved {} above {}",
            s.value,
            v.value
        );
        if s.minimiser.kind == MinimiserKind::Bound {
            bounded += 1;
            assert!(s.value < v.value);
        }
        let reference = reference_minimum(&slow, &ball, &x, v.horizon).min(full.cap());
        assert!(
            (v.value - reference).abs() < 1e-6,
            "{} vs {reference}",
            v.value
        );
    }
    assert!(bounded > 0, "the starved search never ran out");
}

/// A random scalar: finite ordinary, huge, tiny, zero, NaN or infinite.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -4.0..4.0f64,
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(1e155), Just(-1e200), Just(f64::MAX)],
        1 => prop_oneof![Just(1e-300), Just(-5e-324), Just(0.0), Just(-0.0)],
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn every_value_function_follows_the_rule_on_any_state(a in wild(), b in wild()) {
        let x = Vector2::new(a, b);
        let ball = Ball::new(V2::new(0.0, -1.0), 0.3).unwrap();
        let cf = ClosedFormValue::new(spiral(), ball, ClosedFormSettings::default()).unwrap();
        let ro = RolloutValue::new(spiral(), ball, RolloutSettings::default()).unwrap();
        let soft = SoftminValue::new(
            spiral(),
            ball,
            SoftminSettings::default().with_horizon(Default::default()).with_samples(64).with_sharpness(30.0),
        )
        .unwrap();
        for r in [cf.evaluate(&x), ro.evaluate(&x), soft.evaluate(&x)] {
            prop_assert!(follows_the_rule(&r), "{x:?}: {r:?}");
            if !(a.is_finite() && b.is_finite()) {
                prop_assert!(matches!(r, Err(Error::NotFinite { .. })), "{:?}", r);
            }
        }
    }

    #[test]
    fn faulty_safety_functions_are_errors_or_unvisited(
        nx in -1.0..1.0f64,
        ny in -1.0..1.0f64,
        offset in -4.0..4.0f64,
        mode in 0u8..3,
        a in -3.0..3.0f64,
        b in -3.0..3.0f64,
    ) {
        let faulty = Faulty {
            ball: Ball::new(V2::new(0.0, -1.0), 0.3).unwrap(),
            normal: V2::new(nx, ny),
            offset,
            mode,
        };
        let x = SVector::<f64, 2>::new(a, b);
        let cf = ClosedFormValue::new(spiral(), faulty, ClosedFormSettings::default());
        let ro = RolloutValue::new(spiral(), faulty, RolloutSettings::default());
        // Assumption 3 may fail with NaN near the attractor: a typed error too.
        for r in [cf.map(|v| v.evaluate(&x)), ro.map(|v| v.evaluate(&x))] {
            match r {
                Err(e) => prop_assert!(matches!(e, Error::AttractorNotClear { .. }), "{:?}", e),
                Ok(r) => {
                    prop_assert!(follows_the_rule(&r), "{r:?}");
                    if faulty.normal.dot(&x) > offset {
                        prop_assert!(matches!(r, Err(Error::NotFinite { .. })), "{:?}", r);
                    }
                }
            }
        }
    }
}
