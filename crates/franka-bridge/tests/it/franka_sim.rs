//! The opt-in tier: the `fci` backend against franka-sim (PyPI, MuJoCo) with motion limits
//! enforced, started headless on 127.0.0.1 inside a private network namespace
//! (`tests/franka-sim/run.sh`), on an FR3 model written offline from
//! `$DSREACH_DATA_DIR/robots/fr3.urdf` by `tests/franka-sim/fr3_mjcf.py`. Runs only with
//! `DSREACH_FRANKA_SIM=1` and the `fci` feature:
//!
//! ```text
//! DSREACH_FRANKA_SIM=1 PATH=/path/to/venv/bin:$PATH \
//!     cargo test -p franka-bridge --features fci --test it franka_sim -- --nocapture
//! ```

use franka_bridge::log::{read_log, LogEnd};
use std::path::Path;
use std::process::Command;

#[test]
fn the_fci_backend_moves_franka_sim_toward_the_goal_without_a_reflex() {
    if std::env::var("DSREACH_FRANKA_SIM").as_deref() != Ok("1") {
        eprintln!(
            "franka-sim tier skipped: set DSREACH_FRANKA_SIM=1 and build with --features fci (README)"
        );
        return;
    }
    if !cfg!(feature = "fci") {
        panic!("DSREACH_FRANKA_SIM=1 needs the fci feature: cargo test -p franka-bridge --features fci");
    }
    // The URDF from the data folder, or a one-line skip (a failure under DSREACH_REQUIRE_DATA=1).
    let Some(urdf) =
        datasets::test_data::or_skip(datasets::test_data::file("robots/fr3.urdf")).unwrap()
    else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/franka-sim");
    let out = std::env::temp_dir().join(format!("dsreach-franka-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let log = out.join("run.mcap");
    let text = std::fs::read_to_string(root.join("fci-sim.toml"))
        .unwrap()
        .replace(
            "path = \"franka-sim.mcap\"",
            &format!("path = {:?}", log.to_str().unwrap()),
        );
    let config = out.join("fci-sim.toml");
    std::fs::write(&config, text).unwrap();
    let run = Command::new(root.join("run.sh"))
        .args([
            env!("CARGO_BIN_EXE_dsreach-franka"),
            config.to_str().unwrap(),
            out.to_str().unwrap(),
            urdf.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    eprintln!("{stdout}\n{stderr}");
    // A reflex (a limit or discontinuity abort) ends the motion with an error: exit status 1.
    assert!(
        run.status.success(),
        "dsreach-franka against franka-sim failed"
    );
    assert!(stdout.contains("stopped: requested"), "{stdout}");
    let read = read_log(&log).unwrap();
    assert_eq!(read.end, LogEnd::Complete);
    assert_eq!(read.incomplete_ticks, 0);
    let first = read.ticks.first().unwrap();
    let last = read.ticks.last().unwrap();
    let goal = [0.40, 0.30, 0.40];
    let distance = |p: [f64; 3]| (0..3).map(|i| (p[i] - goal[i]).powi(2)).sum::<f64>().sqrt();
    let (d0, d1) = (
        distance(first.end_effector.position),
        distance(last.end_effector.position),
    );
    assert!(d1 < d0 - 0.05, "moved from {d0} m to {d1} m of the goal");
    assert!(
        read.ticks.iter().all(|t| t.safety > 0.0),
        "contact with the sphere"
    );
}
