//! The SE(3) LieFlow DS on the CLFD skills (issue 14, item 2): the committed weights
//! (`fixtures/models/lieflow_<skill>.json`, written by `cargo xtask train-lieflow --out-dir
//! fixtures/models`) are what training gives for a seed, and on every skill every demonstration
//! start settles at the goal pose (position within 1 cm, orientation within 0.05 rad) and the
//! reproduction follows the demonstrations.

use datasets::{load_clfd, test_data, CLFD_DT};
use ds_learn::{chart_trajectories, evaluate_lieflow, fit_lieflow, goal_pose, LieFlowSettings};
use ds_models::lieflow::{LieFlowDs, LieFlowParameters};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A CLFD skill's demonstrations as poses (metres), or `None` (skipped with one line naming
/// DSREACH_DATA_DIR, unless DSREACH_REQUIRE_DATA=1, which fails).
fn clfd_poses(task: &str) -> Option<Vec<Vec<Isometry3<f64>>>> {
    let (demos, _) = test_data::or_skip(load_clfd(task, &test_data::source()))
        .unwrap_or_else(|e| panic!("CLFD {task}: {e}"))?;
    Some(demos.iter().map(|d| d.poses()).collect())
}

#[derive(serde::Deserialize)]
struct SkillFile {
    goal_translation: [f64; 3],
    goal_quaternion_wxyz: [f64; 4],
    time_step: f64,
    lieflow: LieFlowParameters,
}

/// The committed weights of a skill and their goal pose.
fn committed(task: &str) -> (Isometry3<f64>, LieFlowParameters) {
    let path = format!(
        "{}/../../fixtures/models/lieflow_{task}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let file: SkillFile = serde_json::from_str(&text).unwrap();
    assert_eq!(file.time_step, CLFD_DT);
    let [w, i, j, k] = file.goal_quaternion_wxyz;
    let goal = Isometry3::from_parts(
        Translation3::from(Vector3::from(file.goal_translation)),
        UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k)),
    );
    (goal, file.lieflow)
}

#[test]
fn committed_lieflow_skills_settle_at_the_goal_pose_and_follow_the_demonstrations() {
    for task in ["pouring", "bottle2shelf", "platestandingtolying", "openbox"] {
        let Some(poses) = clfd_poses(task) else {
            return;
        };
        let (goal, parameters) = committed(task);
        // The committed goal is the mean final pose of the data.
        let mean = goal_pose(&poses).unwrap();
        assert!((mean.translation.vector - goal.translation.vector).norm() < 1e-12);
        assert!(mean.rotation.angle_to(&goal.rotation) < 1e-9);
        // The untrained model of the same rate and scales: no layers, so the chart field is
        // -alpha x_hat (straight lines in the chart): what training must beat.
        let straight = LieFlowDs::new(LieFlowParameters {
            layers: vec![],
            ..parameters.clone()
        })
        .unwrap();
        let ds = LieFlowDs::new(parameters).unwrap();
        let e = evaluate_lieflow(&ds, &goal, &poses, CLFD_DT, 0.01, 0.05).unwrap();
        let base = evaluate_lieflow(&straight, &goal, &poses, CLFD_DT, 0.01, 0.05).unwrap();
        println!(
            "{task}: rate {:.3} 1/s, position error {:.1} mm, orientation error {:.3} rad, DTW {:.1} mm (untrained {:.1} mm), at the last sample {:.1} mm / {:.3} rad, settled after {:.1} s",
            ds.rate(),
            e.position_error * 1e3,
            e.orientation_error,
            e.dtw * 1e3,
            base.dtw * 1e3,
            e.end_position * 1e3,
            e.end_orientation,
            e.settling_time
        );
        // Every start settles within 1 cm and 0.05 rad of the goal pose within 60 s (the
        // demonstrations last 10 s; the learned latent rate is slow where they end slowly).
        assert!(e.converged_within(60.0), "{task}: {e:?}");
        // The reproduction follows the demonstrated paths: its DTW is well below that of the
        // straight chart decay, and within a few centimetres (the demonstrations span tens of
        // centimetres and up to 2 rad; the exponential latent decay is slower than the
        // demonstrations at their start, so the time-aligned errors are larger than the DTW).
        assert!(
            e.dtw < 0.8 * base.dtw,
            "{task}: {e:?} vs untrained {base:?}"
        );
        assert!(
            e.dtw < 0.06 && e.position_error < 0.12 && e.orientation_error < 0.3,
            "{task}: {e:?}"
        );
        // The slope penalty keeps the global Lipschitz bound of psi^-1, which the certificate
        // and the value function's window bounds use, moderate (1e6 and more without it).
        assert!(ds.bijection().inverse_lipschitz() < 200.0, "{task}");
    }
}

#[test]
fn training_on_pouring_reproduces_the_committed_weights() {
    let Some(poses) = clfd_poses("pouring") else {
        return;
    };
    let (_, parameters) = committed("pouring");
    // The path of `cargo xtask train-lieflow`: the goal from the data, then its chart.
    let goal = goal_pose(&poses).unwrap();
    let charts = chart_trajectories(&goal, &poses, CLFD_DT).unwrap();
    let mut reports = 0;
    let fit = fit_lieflow(&charts, &LieFlowSettings::default(), &mut |_| reports += 1).unwrap();
    assert!(reports > 2);
    // The loss includes the slope penalty (zero at the start).
    assert!(
        fit.loss < 0.6 * fit.initial_loss,
        "{} from {}",
        fit.loss,
        fit.initial_loss
    );
    let flat = |p: &LieFlowParameters| -> Vec<f64> {
        let mut v = p.scales.clone();
        v.push(p.rate);
        for l in &p.layers {
            for part in [&l.mixing, &l.frequencies, &l.phases, &l.weights, &l.linear] {
                v.extend_from_slice(part);
            }
        }
        v
    };
    let (a, b) = (flat(&fit.parameters), flat(&parameters));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    // Bit-identical on the machine that wrote them; 1e-9 leaves room for another libm's last
    // bits in sin, cos and exp over 3000 Adam steps.
    assert!(
        worst < 1e-9,
        "retrained weights differ from the committed ones by {worst:e}"
    );
}
