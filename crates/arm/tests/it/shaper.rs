//! The shapers: no joint limit is broken at any 1 kHz step whatever the command sequence
//! (proptest), the twist tracker follows a step and keeps its bounds, and the joint shaper follows
//! a feasible command exactly.

use crate::support::*;
use arm::{
    fr3, ArmShaper, ArmShaperSettings, JointLimits, JointShaper, JointVector, LimitMargins,
    SerialChain, SimulatedArm, Twist, TwistShaper, TwistShaperSettings, JOINTS,
};
use nalgebra::Vector3;
use proptest::prelude::*;

const H: f64 = 1e-3;

/// Independent check of a command sequence against `limits`: a_k = (v_k - v_{k-1}) / h,
/// j_k = (a_k - a_{k-1}) / h, q_k = q_{k-1} + h v_k, from rest at q0. Returns the first breach.
struct Checker {
    limits: JointLimits,
    q: JointVector,
    v: JointVector,
    a: JointVector,
    step: usize,
}

impl Checker {
    fn new(limits: &JointLimits, q0: &JointVector) -> Self {
        Self {
            limits: *limits,
            q: *q0,
            v: JointVector::zeros(),
            a: JointVector::zeros(),
            step: 0,
        }
    }

    fn check(&mut self, v: &JointVector) -> Result<(), String> {
        self.step += 1;
        let l = &self.limits;
        for i in 0..JOINTS {
            let a = (v[i] - self.v[i]) / H;
            let j = (a - self.a[i]) / H;
            let q = self.q[i] + H * v[i];
            let k = self.step;
            if !(l.lower[i] <= q && q <= l.upper[i]) {
                return Err(format!(
                    "step {k} joint {}: q = {q} outside [{}, {}]",
                    i + 1,
                    l.lower[i],
                    l.upper[i]
                ));
            }
            if v[i].abs() > l.velocity[i] {
                return Err(format!("step {k} joint {}: v = {}", i + 1, v[i]));
            }
            if a.abs() > l.acceleration[i] {
                return Err(format!("step {k} joint {}: a = {a}", i + 1));
            }
            if j.abs() > l.jerk[i] {
                return Err(format!("step {k} joint {}: j = {j}", i + 1));
            }
            self.q[i] = q;
            self.a[i] = a;
        }
        self.v = *v;
        Ok(())
    }
}

/// A start inside the limits: anywhere, or within 2 cm of a bound.
fn start() -> impl Strategy<Value = JointVector> {
    proptest::collection::vec((0.0..1.0f64, 0u8..3), JOINTS).prop_map(|v| {
        JointVector::from_fn(|i, _| {
            let (lo, hi) = (fr3::POSITION_LOWER[i], fr3::POSITION_UPPER[i]);
            let (u, near) = v[i];
            match near {
                0 => lo + (hi - lo) * u,
                1 => lo + 0.02 * u,
                _ => hi - 0.02 * u,
            }
        })
    })
}

/// Piecewise-constant desired joint velocities: up to 12 segments of 1-300 steps, each joint's
/// value up to twice its velocity limit (or exactly zero).
fn joint_commands() -> impl Strategy<Value = Vec<(usize, JointVector)>> {
    let segment = (
        1usize..300,
        proptest::collection::vec((-2.0..2.0f64, any::<bool>()), JOINTS),
    )
        .prop_map(|(n, v)| {
            (
                n,
                JointVector::from_fn(|i, _| {
                    if v[i].1 {
                        v[i].0 * fr3::VELOCITY[i]
                    } else {
                        0.0
                    }
                }),
            )
        });
    proptest::collection::vec(segment, 1..12)
}

fn limits_with_margins() -> JointLimits {
    JointLimits::fr3()
        .with_margins(&LimitMargins {
            position: 0.01,
            velocity: 0.9,
            acceleration: 0.9,
            jerk: 0.9,
        })
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn joint_shaper_never_breaks_a_limit(q0 in start(), commands in joint_commands(), margins in any::<bool>()) {
        let limits = if margins { limits_with_margins() } else { JointLimits::fr3() };
        let q0 = JointVector::from_fn(|i, _| q0[i].clamp(limits.lower[i], limits.upper[i]));
        let mut shaper = JointShaper::new(&limits, &q0, H).unwrap();
        let mut checker = Checker::new(&limits, &q0);
        let mut plant = SimulatedArm::new(&limits, &q0, H).unwrap();
        for (steps, desired) in &commands {
            for _ in 0..*steps {
                let c = shaper.step(desired).unwrap();
                if let Err(e) = checker.check(&c.velocity) { return Err(TestCaseError::fail(e)); }
                let p = plant.step(&c.velocity).unwrap();
                prop_assert!(p.violation.is_none(), "{:?}", p.violation);
                prop_assert_eq!(p.state.position, c.position);
            }
        }
        // Then stop: the shaper brakes to rest within the limits.
        for _ in 0..600 {
            let c = shaper.step(&JointVector::zeros()).unwrap();
            if let Err(e) = checker.check(&c.velocity) { return Err(TestCaseError::fail(e)); }
        }
        prop_assert_eq!(shaper.state().velocity, JointVector::zeros());
    }

    #[test]
    fn arm_shaper_never_breaks_a_limit(
        twists in proptest::collection::vec(
            (proptest::collection::vec(-1.0..1.0f64, 6), 1usize..40), 1..40),
        scale in 0.05..2.0f64,
    ) {
        // Random 100 Hz twist targets (held 10 ms each, some held longer), up to 2 m/s and 2 rad/s.
        let limits = limits_with_margins();
        let q0 = JointVector::from(fr3::HOME);
        let mut shaper = ArmShaper::new(SerialChain::fr3(), &limits, &ArmShaperSettings::default(), &q0).unwrap();
        let mut plant = SimulatedArm::new(&limits, &q0, H).unwrap();
        let mut checker = Checker::new(&limits, &q0);
        for (t, holds) in &twists {
            let target = Twist {
                linear: Vector3::new(t[0], t[1], t[2]) * scale,
                angular: Vector3::new(t[3], t[4], t[5]) * scale,
            };
            for _ in 0..10 * holds {
                let q = plant.state().position;
                let c = shaper.step(&target, &q).unwrap();
                if let Err(e) = checker.check(&c.command.velocity) { return Err(TestCaseError::fail(e)); }
                let p = plant.step(&c.command.velocity).unwrap();
                prop_assert!(p.violation.is_none(), "{:?}", p.violation);
            }
        }
    }
}

#[test]
fn joint_shaper_follows_a_feasible_command_exactly() {
    let limits = JointLimits::fr3();
    let q0 = JointVector::from(fr3::HOME);
    let mut shaper = JointShaper::new(&limits, &q0, H).unwrap();
    let desired = JointVector::from([0.1, -0.2, 0.15, 0.1, -0.3, 0.2, 0.4]);
    let mut reached = None;
    for k in 0..200 {
        let c = shaper.step(&desired).unwrap();
        assert_eq!(c.limited_joints, 0);
        if c.velocity == desired {
            reached.get_or_insert(k);
        }
    }
    // A 0.4 rad/s change at 10 rad/s^2 and 5000 rad/s^3 takes about 42 ms.
    let k = reached.expect("never reached the command");
    assert!(k < 60, "reached after {k} steps");
    assert_eq!(shaper.state().velocity, desired);
}

#[test]
fn joint_shaper_stops_at_a_position_limit() {
    let limits = JointLimits::fr3();
    let q0 = JointVector::from(fr3::HOME);
    let mut shaper = JointShaper::new(&limits, &q0, H).unwrap();
    let mut checker = Checker::new(&limits, &q0);
    // Drive joint 4 (home -2.356, upper -0.1169) up at full speed and keep asking.
    let mut desired = JointVector::zeros();
    desired[3] = 10.0;
    let mut limited = 0;
    for _ in 0..3000 {
        let c = shaper.step(&desired).unwrap();
        checker.check(&c.velocity).unwrap();
        limited += c.limited_joints;
    }
    let s = shaper.state();
    assert!(limited > 0);
    assert_eq!(s.velocity[3], 0.0);
    assert!(s.position[3] <= limits.upper[3]);
    // Braking was timely, not early: it stopped within 5 mrad of the limit.
    assert!(
        limits.upper[3] - s.position[3] < 5e-3,
        "stopped {} rad short",
        limits.upper[3] - s.position[3]
    );
}

#[test]
fn twist_shaper_follows_a_step_and_keeps_its_bounds() {
    let settings = TwistShaperSettings::default();
    let mut shaper = TwistShaper::new(settings).unwrap();
    let target = Twist {
        linear: Vector3::new(0.2, -0.1, 0.05),
        angular: Vector3::new(0.0, 0.5, -0.3),
    };
    let (mut a_prev, mut w_prev) = (Vector3::zeros(), Vector3::zeros());
    let (mut v_prev, mut o_prev) = (Vector3::zeros(), Vector3::zeros());
    let mut overshoot = 0.0_f64;
    for k in 0..1000 {
        let t = shaper.step(&target).unwrap();
        let a = (t.linear - v_prev) / H;
        let w = (t.angular - o_prev) / H;
        let tol = 1.0 + 1e-9;
        assert!(
            a.norm() <= settings.linear_acceleration * tol,
            "step {k}: |a| = {}",
            a.norm()
        );
        assert!(
            (a - a_prev).norm() / H <= settings.linear_jerk * tol,
            "step {k}: linear jerk"
        );
        assert!(w.norm() <= settings.angular_acceleration * tol);
        assert!((w - w_prev).norm() / H <= settings.angular_jerk * tol);
        // Overshoot along the step direction.
        let along = t.linear.dot(&target.linear) / target.linear.norm_squared();
        overshoot = overshoot.max(along - 1.0);
        (a_prev, w_prev, v_prev, o_prev) = (a, w, t.linear, t.angular);
        if k >= 500 {
            assert!(
                (t.linear - target.linear).norm() < 1e-4,
                "step {k}: {}",
                t.linear - target.linear
            );
            assert!((t.angular - target.angular).norm() < 1e-4);
        }
    }
    assert!(overshoot < 0.01, "overshoot {overshoot}");
}

#[test]
fn twist_shaper_bounds_hold_under_random_100_hz_targets() {
    use rand::Rng;
    let settings = TwistShaperSettings::default();
    let mut shaper = TwistShaper::new(settings).unwrap();
    let mut rng = rng(20);
    let (mut a_prev, mut v_prev) = (Vector3::zeros(), Vector3::zeros());
    let mut target = Twist::zero();
    for k in 0..20_000 {
        if k % 10 == 0 {
            target.linear = Vector3::from_fn(|_, _| rng.random_range(-1.5..1.5));
            target.angular = Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
        }
        let t = shaper.step(&target).unwrap();
        let a = (t.linear - v_prev) / H;
        assert!(a.norm() <= settings.linear_acceleration * (1.0 + 1e-9));
        assert!((a - a_prev).norm() / H <= settings.linear_jerk * (1.0 + 1e-9));
        (a_prev, v_prev) = (a, t.linear);
    }
}
