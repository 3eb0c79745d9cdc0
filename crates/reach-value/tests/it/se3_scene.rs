//! The SE(3) test scene, shared by the integration tests (`se3.rs`) and the SE(3) benches of
//! reach-value and safety-qp (included there with `#[path]`): random valid LieFlow weights, the
//! goal pose, the nominal start, and a 5 cm ball on the nominal end-effector path; and the
//! committed CLFD skills' trained weights with their goal poses.
#![allow(dead_code)]

use ds_models::lieflow::{LieCouplingParameters, LieFlowDs, LieFlowParameters};
use ds_models::Flow;
use geometry::Ball;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::ChartSafety;

/// Valid LieFlow weights from a seed: `layers` coupling layers of `features` random-Fourier
/// features, random orthogonal mixing (QR of a uniform matrix), small weights, attractor at the
/// goal (x_hat = 0), scales 0.2 m and 1.5 rad, decay rate `rate`.
pub fn lieflow_parameters(
    seed: u64,
    layers: usize,
    features: usize,
    rate: f64,
) -> LieFlowParameters {
    let mut rng = SmallRng::seed_from_u64(seed);
    let layers = (0..layers)
        .map(|_| {
            let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let q = m.qr().q();
            LieCouplingParameters {
                mixing: (0..36).map(|k| q[(k / 6, k % 6)]).collect(),
                frequencies: (0..3 * features)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect(),
                phases: (0..features)
                    .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                    .collect(),
                weights: (0..3 * features)
                    .map(|_| rng.random_range(-0.01..0.01))
                    .collect(),
                linear: (0..9).map(|_| rng.random_range(-0.05..0.05)).collect(),
            }
        })
        .collect();
    LieFlowParameters {
        attractor: vec![0.0; 6],
        scales: vec![0.2, 0.2, 0.2, 1.5, 1.5, 1.5],
        layers,
        rate,
    }
}

/// The goal pose: 0.5 m in front of the base, 0.3 m up, the gripper pointing down.
pub fn goal() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.3),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

/// The nominal start the obstacle is placed against.
pub const START: [f64; 6] = [0.3, 0.2, -0.1, 0.8, -0.5, 0.3];

/// The scene: the DS, and a 5 cm ball centred on the nominal end-effector path from [`START`],
/// at its first point 15 cm from the start.
pub fn scene(seed: u64, layers: usize, features: usize) -> (LieFlowDs, ChartSafety<Ball<3>>) {
    let ds = LieFlowDs::new(lieflow_parameters(seed, layers, features, 1.0)).unwrap();
    let x0 = Vector6::from_column_slice(&START);
    let g = goal();
    let p0 = se3::chart_position(&g, &x0);
    let centre = (0..=2000)
        .map(|k| se3::chart_position(&g, &Flow::flow(&ds, &x0, k as f64 * 0.005)))
        .find(|p| (p - p0).norm() >= 0.15)
        .unwrap();
    assert!((centre - g.translation.vector).norm() > 0.1);
    let ball = Ball::new(centre, 0.05).unwrap();
    (ds, ChartSafety::new(g, ball).unwrap())
}

/// The committed trained LieFlow of a CLFD skill (`fixtures/models/lieflow_<name>.json`,
/// written by `cargo xtask train-lieflow`) and its goal pose.
pub fn trained_skill(name: &str) -> (LieFlowDs, Isometry3<f64>) {
    #[derive(serde::Deserialize)]
    struct SkillFile {
        goal_translation: [f64; 3],
        goal_quaternion_wxyz: [f64; 4],
        lieflow: LieFlowParameters,
    }
    let path = format!(
        "{}/../../fixtures/models/lieflow_{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let file: SkillFile = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let [w, i, j, k] = file.goal_quaternion_wxyz;
    let goal = Isometry3::from_parts(
        Translation3::from(nalgebra::Vector3::from(file.goal_translation)),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, i, j, k)),
    );
    (LieFlowDs::new(file.lieflow).unwrap(), goal)
}
