//! Learn a certified LPV-DS from your own demonstrations in a CSV file, and check it.
//!
//! The CSV has one row per sample, `demo,t,x,y,vx,vy` (SI units: s, m, m/s), every
//! demonstration ending at the attractor. This example first writes such a file from synthetic
//! demonstrations of a known stable nonlinear DS (a curved approach to x* = 0), so it runs
//! anywhere; pass your own file to learn from it instead.
//!
//! It fits the LPV-DS (GMM, then the P- and A-steps under the stability LMIs), whose certificate
//! `LpvDs::new` has checked, then checks the decrease of V_L on a grid around the data and the
//! reproduction of every demonstration.
//!
//! Run: `cargo run -p ds-learn --example learn_from_csv [-- demos.csv]`

use ds_learn::evaluation::evaluate;
use ds_learn::{fit_lpvds, LpvSettings, Trajectory};
use ds_models::{sample_grid, DynamicalSystem};
use nalgebra::Vector2;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The synthetic ground truth (m, m/s): x_dot = A x + a bend that fades near x*.
fn truth(x: &Vector2<f64>) -> Vector2<f64> {
    let bend = 0.6 * (-x.norm_squared() / 0.02).exp();
    Vector2::new(-x.x + bend * x.y, -1.5 * x.y - bend * x.x)
}

const DT: f64 = 0.01;

/// Writes demonstrations of [`truth`] from five starts, 0.1-0.2 m from x*, as CSV.
fn write_synthetic_csv(path: &std::path::Path) -> std::io::Result<()> {
    let mut text = String::from("demo,t,x,y,vx,vy\n");
    for (k, start) in [
        (0.15, 0.1),
        (0.2, -0.05),
        (-0.1, 0.15),
        (0.05, 0.18),
        (0.18, 0.12),
    ]
    .into_iter()
    .enumerate()
    {
        let mut x = Vector2::new(start.0, start.1);
        for i in 0..=600 {
            // The last sample at rest on the attractor, as recorded demonstrations end.
            let (p, v) = if i == 600 {
                (Vector2::zeros(), Vector2::zeros())
            } else {
                (x, truth(&x))
            };
            let _ = writeln!(
                text,
                "{k},{:.3},{},{},{},{}",
                i as f64 * DT,
                p.x,
                p.y,
                v.x,
                v.y
            );
            x += DT * truth(&x); // Euler at 100 Hz: fine enough for demonstrations
        }
    }
    std::fs::write(path, text)
}

/// Reads `demo,t,x,y,vx,vy` rows into one trajectory per demo id, with a line number in every
/// error.
fn read_csv(path: &std::path::Path) -> Result<Vec<Trajectory>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path)?;
    let mut demos: BTreeMap<u64, Trajectory> = BTreeMap::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let [id, _t, x, y, vx, vy] = fields[..] else {
            return Err(format!("{}:{}: expected 6 fields", path.display(), n + 1).into());
        };
        let number = |s: &str| -> Result<f64, String> {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    format!("{}:{}: `{s}` is not a finite number", path.display(), n + 1)
                })
        };
        let demo = demos
            .entry(
                id.parse()
                    .map_err(|_| format!("{}:{}: bad demo id", path.display(), n + 1))?,
            )
            .or_insert_with(|| Trajectory {
                positions: Vec::new(),
                velocities: Vec::new(),
            });
        demo.positions.push(Vector2::new(number(x)?, number(y)?));
        demo.velocities.push(Vector2::new(number(vx)?, number(vy)?));
    }
    Ok(demos.into_values().collect())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = match std::env::args().nth(1) {
        Some(p) => std::path::PathBuf::from(p),
        None => {
            let p = std::env::temp_dir().join(format!("dsreach-demos-{}.csv", std::process::id()));
            write_synthetic_csv(&p)?;
            p
        }
    };
    let demos = read_csv(&path)?;
    println!("{}: {} demonstrations", path.display(), demos.len());

    let fit = fit_lpvds(
        &demos,
        Vector2::zeros(),
        &LpvSettings::default(),
        &mut |_| {},
    )?;
    let ds = &fit.ds;
    println!(
        "K = {} components, certified decay rate alpha_L = {:.3} 1/s",
        ds.parameters().priors.len(),
        ds.certificate().decay_rate()
    );

    // V_L decreases at every state of a grid over the data's region (not only where it was fitted).
    let grid = sample_grid(&Vector2::zeros(), 0.25, 51)?;
    ds.certificate().check_samples(ds, &grid)?;

    // Reproductions from every demonstration start reach x*, close to the demonstrated paths.
    let metrics = evaluate(ds, &demos, DT, 1e-3)?;
    let speed = demos
        .iter()
        .flat_map(|d| d.velocities.iter())
        .map(|v| v.norm())
        .sum::<f64>()
        / demos.iter().map(|d| d.velocities.len()).sum::<usize>() as f64;
    println!(
        "velocity error {:.4} m/s (mean speed {speed:.4} m/s), RMSE {:.4} m, DTW {:.4} m, converged: {}",
        metrics.velocity_error, metrics.rmse, metrics.dtw, metrics.converged
    );
    assert!(metrics.converged, "a reproduction missed the attractor");
    assert!(metrics.velocity_error < 0.25 * speed, "the fit is poor");
    Ok(())
}
