//! The simulated arm: follows admissible commands exactly, reports and saturates the others,
//! deterministic.

use arm::{fr3, JointLimits, JointVector, LimitKind, SimulatedArm};

#[test]
fn follows_an_admissible_command_exactly() {
    let limits = JointLimits::fr3();
    let q0 = JointVector::from(fr3::HOME);
    let mut arm = SimulatedArm::new(&limits, &q0, 1e-3).unwrap();
    // Accelerations 4, 8, 8, 4, 0 rad/s^2 (jerks of 4000 rad/s^3 at most): admissible.
    let mut v = 0.0;
    for a in [4.0, 8.0, 8.0, 4.0, 0.0] {
        v += 1e-3 * a;
        let step = arm.step(&JointVector::repeat(v)).unwrap();
        assert!(step.violation.is_none(), "{:?}", step.violation);
        assert_eq!(step.state.velocity, JointVector::repeat(v));
    }
    assert_eq!(arm.violations(), 0);
    assert!((arm.time() - 5e-3).abs() < 1e-15);
}

#[test]
fn reports_and_saturates_a_jump() {
    let limits = JointLimits::fr3();
    let q0 = JointVector::from(fr3::HOME);
    let mut arm = SimulatedArm::new(&limits, &q0, 1e-3).unwrap();
    let mut command = JointVector::zeros();
    command[1] = 0.5; // a 0.5 rad/s step: 500 rad/s^2 in one step
    let step = arm.step(&command).unwrap();
    let v = step.violation.unwrap();
    assert_eq!((v.joint, v.kind), (2, LimitKind::Jerk));
    assert!((v.value - 5e5).abs() < 1e-6 && v.limit == 5000.0);
    // Saturated: jerk 5000 for one step.
    assert!((step.state.acceleration[1] - 5.0).abs() < 1e-9);
    assert_eq!(arm.violations(), 1);
}

#[test]
fn stops_at_a_position_limit_and_is_deterministic() {
    let limits = JointLimits::fr3();
    let mut q0 = JointVector::from(fr3::HOME);
    q0[0] = limits.upper[0] - 1e-4;
    let run = || {
        let mut arm = SimulatedArm::new(&limits, &q0, 1e-3).unwrap();
        let mut command = JointVector::zeros();
        let mut kinds = Vec::new();
        for k in 0..100 {
            command[0] = (k as f64 * 0.004).min(1.0);
            if let Some(v) = arm.step(&command).unwrap().violation {
                kinds.push(v.kind);
            }
            assert!(arm.state().position[0] <= limits.upper[0]);
        }
        (*arm.state(), kinds)
    };
    let (a, kinds) = run();
    assert!(kinds.contains(&LimitKind::Position));
    assert_eq!(run().0, a);
}
