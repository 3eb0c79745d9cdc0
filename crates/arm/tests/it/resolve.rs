//! Damped least-squares resolution: exact tracking away from singularities, agreement with an
//! independent SVD form, the posture term in the null space, bounded output at a singularity and
//! direction-preserving velocity scaling.

use crate::support::*;
use arm::{
    fr3, Jacobian, JointLimits, JointVector, ResolutionSettings, Resolver, SerialChain, Twist,
};
use nalgebra::{DMatrix, DVector, Vector3, Vector6};

fn xi(t: &Twist) -> Vector6<f64> {
    Vector6::new(
        t.linear.x,
        t.linear.y,
        t.linear.z,
        t.angular.x,
        t.angular.y,
        t.angular.z,
    )
}

fn random_twist(rng: &mut rand::rngs::SmallRng, scale: f64) -> Twist {
    use rand::Rng;
    Twist {
        linear: Vector3::from_fn(|_, _| rng.random_range(-scale..scale)),
        angular: Vector3::from_fn(|_, _| rng.random_range(-scale..scale)),
    }
}

/// dq = V diag(sigma / (sigma^2 + lambda^2)) U^T xi from nalgebra's SVD of J (dynamic).
fn svd_resolution(j: &Jacobian, xi: &Vector6<f64>, damping: f64) -> JointVector {
    let svd = DMatrix::from_column_slice(6, 7, j.as_slice()).svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut dq = DVector::zeros(7);
    for k in 0..svd.singular_values.len() {
        let s = svd.singular_values[k];
        let c = u.column(k).dot(&DVector::from_column_slice(xi.as_slice())) * s
            / (s * s + damping * damping);
        dq += vt.row(k).transpose() * c;
    }
    JointVector::from_column_slice(dq.as_slice())
}

#[test]
fn tracks_the_twist_exactly_away_from_singularities_and_matches_svd() {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let no_posture = Resolver::new(
        ResolutionSettings::default().with_posture_gain(0.0),
        &limits,
    )
    .unwrap();
    let mut rng = rng(10);
    let mut checked = 0;
    for _ in 0..500 {
        let q = random_q(&mut rng);
        let j = chain.kinematics(&q).unwrap().jacobian;
        let twist = random_twist(&mut rng, 0.05);
        let r = no_posture.resolve(&j, &q, &twist).unwrap();
        let svd = svd_resolution(&j, &xi(&twist), r.damping);
        assert!(
            (r.joint_velocity - svd).abs().max() < 1e-9 * (1.0 + svd.abs().max()) || r.scale < 1.0
        );
        if r.damping == 0.0 && r.scale == 1.0 {
            checked += 1;
            assert!((j * r.joint_velocity - xi(&twist)).norm() < 1e-9);
            // The posture term lives in the null space: the twist is still met exactly.
            let p = resolver.resolve(&j, &q, &twist).unwrap();
            if p.scale == 1.0 {
                assert!((j * p.joint_velocity - xi(&twist)).norm() < 1e-9);
            }
        }
    }
    assert!(
        checked > 300,
        "only {checked} undamped, unscaled configurations"
    );
}

#[test]
fn posture_term_moves_toward_the_posture_without_moving_the_tcp() {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let mut rng = rng(11);
    for _ in 0..200 {
        let q = random_q(&mut rng);
        let j = chain.kinematics(&q).unwrap().jacobian;
        let r = resolver.resolve(&j, &q, &Twist::zero()).unwrap();
        let toward = JointVector::from(fr3::HOME) - q;
        assert!(r.joint_velocity.dot(&toward) >= -1e-12);
        if r.damping == 0.0 {
            assert!((j * r.joint_velocity).norm() < 1e-9 * (1.0 + r.joint_velocity.norm()));
        }
    }
}

#[test]
fn a_posture_weight_scales_the_posture_term_and_zero_leaves_the_twist_alone() {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let without = Resolver::new(
        ResolutionSettings::default().with_posture_gain(0.0),
        &limits,
    )
    .unwrap();
    let mut rng = rng(12);
    for _ in 0..200 {
        let q = random_q(&mut rng);
        let j = chain.kinematics(&q).unwrap().jacobian;
        let twist = random_twist(&mut rng, 0.05);
        let none = resolver.resolve_with_posture(&j, &q, &twist, 0.0).unwrap();
        let plain = without.resolve(&j, &q, &twist).unwrap();
        assert!((none.joint_velocity - plain.joint_velocity).norm() < 1e-12);
        // A zero twist with no posture term: every joint at rest.
        let rest = resolver
            .resolve_with_posture(&j, &q, &Twist::zero(), 0.0)
            .unwrap();
        assert_eq!(rest.joint_velocity, JointVector::zeros());
        // Weight 1 is `resolve`; weight 1/2 is halfway in the posture term (unscaled cases).
        let full = resolver.resolve_with_posture(&j, &q, &twist, 1.0).unwrap();
        assert_eq!(full, resolver.resolve(&j, &q, &twist).unwrap());
        let half = resolver.resolve_with_posture(&j, &q, &twist, 0.5).unwrap();
        if full.scale == 1.0 && half.scale == 1.0 && none.scale == 1.0 {
            let mid = (full.joint_velocity + none.joint_velocity) / 2.0;
            assert!((half.joint_velocity - mid).norm() < 1e-9);
        }
    }
    for bad in [-0.1, 1.5, f64::NAN] {
        let j = chain
            .kinematics(&JointVector::from(fr3::HOME))
            .unwrap()
            .jacobian;
        let q = JointVector::from(fr3::HOME);
        assert!(matches!(
            resolver.resolve_with_posture(&j, &q, &Twist::zero(), bad),
            Err(arm::Error::InvalidSetting { .. })
        ));
    }
}

#[test]
fn damped_and_bounded_at_a_singularity() {
    let limits = JointLimits::fr3();
    let settings = ResolutionSettings::default().with_posture_gain(0.0);
    let resolver = Resolver::new(settings, &limits).unwrap();
    let chain = SerialChain::fr3();
    let q = JointVector::from(fr3::HOME);
    let mut j = chain.kinematics(&q).unwrap().jacobian;
    // Make it rank-deficient: no z motion at all.
    j.row_mut(2).fill(0.0);
    let twist = Twist {
        linear: Vector3::new(0.0, 0.0, 0.1),
        angular: Vector3::zeros(),
    };
    let r = resolver.resolve(&j, &q, &twist).unwrap();
    // sigma_min comes from the eigenvalues of J J^T: zero to about sqrt(machine epsilon).
    assert!(
        r.smallest_singular_value < 1e-6,
        "{}",
        r.smallest_singular_value
    );
    assert!((r.damping - settings.max_damping).abs() < 1e-9);
    assert!(r.joint_velocity.norm() < 1e-9, "{}", r.joint_velocity);
    // A twist it can follow is damped but bounded by |xi| / (2 lambda).
    let twist = Twist {
        linear: Vector3::new(0.1, 0.0, 0.0),
        angular: Vector3::zeros(),
    };
    let r = resolver.resolve(&j, &q, &twist).unwrap();
    assert!(r.joint_velocity.norm() <= 0.1 / (2.0 * settings.max_damping) + 1e-12);
    let svd = svd_resolution(&j, &xi(&twist), r.damping);
    assert!((r.joint_velocity - svd).abs().max() < 1e-9);
}

#[test]
fn scaling_meets_the_velocity_limits_and_keeps_the_direction() {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let mut wide = limits;
    wide.velocity = JointVector::repeat(1e9);
    let settings = ResolutionSettings::default().with_posture_gain(0.5);
    let (resolver, unlimited) = (
        Resolver::new(settings, &limits).unwrap(),
        Resolver::new(settings, &wide).unwrap(),
    );
    let mut rng = rng(12);
    let mut scaled = 0;
    for _ in 0..300 {
        let q = random_q(&mut rng);
        let j = chain.kinematics(&q).unwrap().jacobian;
        let twist = random_twist(&mut rng, 3.0);
        let r = resolver.resolve(&j, &q, &twist).unwrap();
        let u = unlimited.resolve(&j, &q, &twist).unwrap();
        for i in 0..7 {
            assert!(r.joint_velocity[i].abs() <= limits.velocity[i]);
        }
        assert!(
            (r.joint_velocity - u.joint_velocity * r.scale).norm()
                <= 1e-12 * u.joint_velocity.norm()
        );
        if r.scale < 1.0 {
            scaled += 1;
            let tight = (0..7)
                .map(|i| r.joint_velocity[i].abs() / limits.velocity[i])
                .fold(0.0, f64::max);
            assert!(
                (tight - 1.0).abs() < 1e-12,
                "no joint at its limit: {tight}"
            );
        }
    }
    assert!(scaled > 100);
}
