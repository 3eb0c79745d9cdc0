//! Bad evaluation input and settings get a typed error, never a panic.

use arm::{
    fr3, DynamicLimits, Error, JointLimits, JointShaper, JointVector, LimitMargins,
    ResolutionSettings, Resolver, SerialChain, SimulatedArm, Twist, TwistShaper,
    TwistShaperSettings,
};

#[test]
fn non_finite_evaluation_inputs() {
    let c = SerialChain::fr3();
    let mut q = JointVector::from(fr3::HOME);
    q[3] = f64::NAN;
    assert!(matches!(c.kinematics(&q), Err(Error::NotFinite { .. })));
    assert!(matches!(c.tcp_pose(&q), Err(Error::NotFinite { .. })));
    let limits = JointLimits::fr3();
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let home = JointVector::from(fr3::HOME);
    let j = c.kinematics(&home).unwrap().jacobian;
    let mut twist = Twist::zero();
    twist.angular.y = f64::INFINITY;
    assert!(matches!(
        resolver.resolve(&j, &home, &twist),
        Err(Error::NotFinite { .. })
    ));
    let mut shaper = TwistShaper::new(TwistShaperSettings::default()).unwrap();
    assert!(matches!(shaper.step(&twist), Err(Error::NotFinite { .. })));
    assert_eq!(shaper.twist(), Twist::zero());
    let mut joints = JointShaper::new(&limits, &home, 1e-3).unwrap();
    assert!(matches!(joints.step(&q), Err(Error::NotFinite { .. })));
    let mut plant = SimulatedArm::new(&limits, &home, 1e-3).unwrap();
    assert!(matches!(plant.step(&q), Err(Error::NotFinite { .. })));
    assert_eq!(plant.state().position, home);
}

#[test]
fn settings_out_of_range() {
    let limits = JointLimits::fr3();
    let home = JointVector::from(fr3::HOME);
    for settings in [
        ResolutionSettings::default().with_singular_threshold(0.0),
        ResolutionSettings::default().with_max_damping(f64::NAN),
        ResolutionSettings::default().with_posture_gain(-1.0),
    ] {
        assert!(Resolver::new(settings, &limits).is_err());
    }
    for settings in [
        TwistShaperSettings::default().with_period(0.0),
        TwistShaperSettings::default().with_linear_jerk(-1.0),
        TwistShaperSettings::default().with_tracking_gain(2000.0),
    ] {
        assert!(TwistShaper::new(settings).is_err());
    }
    for margins in [
        LimitMargins {
            velocity: 0.0,
            ..Default::default()
        },
        LimitMargins {
            jerk: 1.5,
            ..Default::default()
        },
        LimitMargins {
            position: 2.0,
            ..Default::default()
        },
        LimitMargins {
            position: -0.1,
            ..Default::default()
        },
    ] {
        assert!(limits.with_margins(&margins).is_err(), "{margins:?}");
    }
    let mut bad = limits;
    bad.jerk[2] = 0.0;
    assert!(matches!(
        bad.validate(),
        Err(Error::InvalidLimit { what: "jerk", .. })
    ));
    let dynamic = DynamicLimits {
        acceleration: JointVector::repeat(f64::NAN),
        ..Default::default()
    };
    assert!(JointLimits::new(&SerialChain::fr3(), &dynamic).is_err());
    let mut outside = home;
    outside[3] = 0.0; // joint 4's upper limit is -0.1169
    assert!(matches!(
        JointShaper::new(&limits, &outside, 1e-3),
        Err(Error::OutsideLimits { joint: 4, .. })
    ));
    assert!(matches!(
        SimulatedArm::new(&limits, &outside, 1e-3),
        Err(Error::OutsideLimits { joint: 4, .. })
    ));
    assert!(JointShaper::new(&limits, &home, -1e-3).is_err());
}
