//! The control path allocates nothing: kinematics, resolution, twist, joint and arm shaper steps
//! and plant steps, counted by the test binary's allocator.

use crate::alloc::allocations;
use arm::{
    fr3, ArmShaper, ArmShaperSettings, JointLimits, JointShaper, JointVector, ResolutionSettings,
    Resolver, SerialChain, SimulatedArm, Twist, TwistShaper, TwistShaperSettings,
};
use nalgebra::Vector3;

#[test]
fn every_control_step_allocates_nothing() {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let home = JointVector::from(fr3::HOME);
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let mut twist_shaper = TwistShaper::new(TwistShaperSettings::default()).unwrap();
    let mut near = home;
    near[3] = limits.upper[3] - 0.05;
    let mut joints = JointShaper::new(&limits, &near, 1e-3).unwrap();
    let mut plant = SimulatedArm::new(&limits, &near, 1e-3).unwrap();
    let mut full =
        ArmShaper::new(chain.clone(), &limits, &ArmShaperSettings::default(), &home).unwrap();
    let target = Twist {
        linear: Vector3::new(0.3, -0.2, 0.1),
        angular: Vector3::new(0.0, 0.4, -0.2),
    };
    let mut push = JointVector::from([0.2, -0.2, 0.3, 2.6, -0.5, 0.4, 1.0]);
    let (_, count) = allocations(|| {
        for k in 0..2000 {
            let q = full.joints().state().position;
            let kin = chain.kinematics(&q).unwrap();
            resolver.resolve(&kin.jacobian, &q, &target).unwrap();
            twist_shaper.step(&target).unwrap();
            if k == 1000 {
                push = -push;
            }
            // Joint 4 pushed into its upper limit: the braking and bisection path.
            let c = joints.step(&push).unwrap();
            plant.step(&c.velocity).unwrap();
            full.step(&target, &q).unwrap();
        }
    });
    assert_eq!(count, 0);
}
